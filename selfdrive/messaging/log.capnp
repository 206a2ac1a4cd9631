@0xd1c5a3e2b4f60718;

# longpilot's message schema. Field names follow openpilot's cereal so its users find them.
# Units: m, m/s, m/s^2, s unless a name says otherwise. Field ids are stable: only append.

struct CanData {
  address @0 :UInt32;
  dat @1 :Data;
  src @2 :UInt8;        # panda bus number (0 radar side, 1 powertrain, 2 camera side); +128 = sent by us
  busTime @3 :UInt16;
}

struct CarParams {
  carName @0 :Text;
  carFingerprint @1 :Text;
  dbcName @2 :Text;
  radarDbcName @3 :Text;
  mass @4 :Float32;                 # kg, with cargo
  wheelbase @5 :Float32;            # m
  preset @6 :Text;                  # a name of selfdrive/car/honda/values.py PRESETS
  planner @7 :Planner;
  controller @8 :Controller;
  longitudinalTuning @9 :LongitudinalPIDTuning;
  computeGbScale @10 :Float32;      # S in gb = control / S
  gasMaxBP @11 :List(Float32);
  gasMaxV @12 :List(Float32);       # gb upper limit
  brakeMaxBP @13 :List(Float32);
  brakeMaxV @14 :List(Float32);     # gb lower limit magnitude
  minSpeedCan @15 :Float32;         # m/s, speeds below read as 0 on CAN
  vEgoStopping @16 :Float32;
  vEgoStarting @17 :Float32;
  stoppingControl @18 :Bool;
  radarTimeStep @19 :Float32;       # s
  openpilotLongitudinalControl @20 :Bool;
  plannerParams @21 :PlannerParams;
  safetyModel @22 :Text;
  steerActuatorDelay @23 :Float32;
  longitudinalActuatorDelay @24 :Float32;  # s, assumed by the planner
  safetyParam @25 :UInt16;          # panda safety param for safetyModel (hondaBosch: 2 = BOSCH_LONG)

  enum Planner {
    linear @0;
    mpc @1;
    idm @2;
  }
  enum Controller {
    pi @0;
    pif @1;
  }
  struct LongitudinalPIDTuning {
    kpBP @0 :List(Float32);
    kpV @1 :List(Float32);
    kiBP @2 :List(Float32);
    kiV @3 :List(Float32);
    kf @4 :Float32;
    overshootAllowance @5 :Float32;   # m/s, Algorithm 1
  }
  struct PlannerParams {
    # linear ACC
    jamDistance @0 :Float32;          # delta, m
    linearTimeHeadway @1 :Float32;    # tau, s
    linearKBP @2 :List(Float32);
    linearKV @3 :List(Float32);       # 1/s
    maxRunawaySpeed @4 :Float32;      # m/s (>0): planned v_rel never below -this
    # MPC
    mpcTimeHeadway @5 :Float32;       # tau, s
    mpcGrid @6 :Text;                 # paper | op10s
    mpcBrakeDecel @7 :Float32;        # B, m/s^2
    wTtc @8 :Float32;
    wDist @9 :Float32;
    wAccel @10 :Float32;
    wJerk @11 :Float32;
    aLeadTau @12 :Float32;            # lambda, 1/s^2
    # IDM
    idmAMax @13 :Float32;
    idmB @14 :Float32;
    idmS0 @15 :Float32;
    idmT @16 :Float32;
    idmDelta @17 :Float32;
    cruiseSpeed @18 :Float32;         # m/s, v0 / set speed when none is on CAN
    # linear ACC, continued
    linearVariant @19 :Text;          # fork (the authors' adaptivecruise, default) | paper (the pure linear law)
    linearPBP @20 :List(Float32);     # m/s, lead speed
    linearPV @21 :List(Float32);      # m/s^2: parabola slope of the fork's desired-speed curve far from the lead
    # MPC, continued
    mpcIterations @22 :UInt16;        # SQP iterations per call: 0 = to convergence, 1 = real-time iteration (ACADO)
  }
}

struct CarState {
  vEgo @0 :Float32;
  aEgo @1 :Float32;
  vEgoRaw @2 :Float32;
  standstill @3 :Bool;
  gasPressed @4 :Bool;
  brakePressed @5 :Bool;
  cruiseState @6 :CruiseState;
  buttonEvents @7 :List(ButtonEvent);
  canValid @8 :Bool;
  canTimeout @9 :Bool;
  wheelSpeeds @10 :WheelSpeeds;
  canErrorCount @11 :UInt32;        # frames dropped by the parser (checksum, counter, length)
  buttonEnable @12 :Bool;           # card: an engagement request in this frame (SET/RESUME released, main on)

  struct CruiseState {
    enabled @0 :Bool;
    available @1 :Bool;
    speed @2 :Float32;
    standstill @3 :Bool;
  }
  struct WheelSpeeds {
    fl @0 :Float32;
    fr @1 :Float32;
    rl @2 :Float32;
    rr @3 :Float32;
  }
  struct ButtonEvent {
    pressed @0 :Bool;
    type @1 :Type;
    enum Type {
      unknown @0;
      altButton1 @1;  # main
      cancel @2;
      decelCruise @3; # SET
      accelCruise @4; # RESUME
    }
  }
}

struct RadarState {
  leadOne @0 :LeadData;
  leadTwo @1 :LeadData;
  canMonoTimes @2 :List(UInt64);
  radarErrors @3 :List(Text);
  droppedPoints @4 :UInt32;         # radar frames rejected (impossible values) since start

  struct LeadData {
    dRel @0 :Float32;
    yRel @1 :Float32;
    vRel @2 :Float32;
    vLead @3 :Float32;
    aLeadK @4 :Float32;
    aLeadTau @5 :Float32;
    status @6 :Bool;
    vLeadK @7 :Float32;
    aRel @8 :Float32;
    trackId @9 :Int32;
  }
}

struct LongitudinalPlan {
  vTarget @0 :Float32;
  aTarget @1 :Float32;
  vStart @2 :Float32;
  aStart @3 :Float32;
  source @4 :Text;                  # linear | mpc | idm | cruise
  solverExecutionTime @5 :Float32;  # s
  hasLead @6 :Bool;
  aTargetMin @7 :Float32;
  aTargetMax @8 :Float32;
  vCruise @9 :Float32;
  mpcSolutionValid @10 :Bool;
  processingDelay @11 :Float32;
}

struct CarControl {
  enabled @0 :Bool;
  longActive @1 :Bool;
  actuators @2 :Actuators;
  hudControl @3 :HUDControl;

  struct Actuators {
    accel @0 :Float32;    # m/s^2 demand (the controller's output before compute_gb)
    gb @1 :Float32;       # gas/brake in [-1, 1], brake negative
    gas @2 :Float32;
    brake @3 :Float32;
    longControlState @4 :LongControlState;
  }
  struct HUDControl {
    setSpeed @0 :Float32;
    leadVisible @1 :Bool;
    leadDistanceBars @2 :UInt8;
  }
}

enum LongControlState {
  off @0;
  pid @1;
  stopping @2;
  starting @3;
}

struct ControlsState {
  enabled @0 :Bool;
  active @1 :Bool;
  longControlState @2 :LongControlState;
  vPid @3 :Float32;
  aPid @4 :Float32;
  upAccelCmd @5 :Float32;
  uiAccelCmd @6 :Float32;
  ufAccelCmd @7 :Float32;
  control @8 :Float32;    # accel demand, m/s^2
  gb @9 :Float32;
  vTarget @10 :Float32;
  aTarget @11 :Float32;
  vEgo @12 :Float32;
  disengageReason @13 :Text; # empty when engaged or never engaged
  planAge @14 :Float32;      # s since the plan in use was made
  cumLagMs @15 :Float32;
}

struct PandaState {
  safetyModel @0 :Text;
  controlsAllowed @1 :Bool;
  txBlocked @2 :UInt32;
  rxInvalid @3 :UInt32;
  heartbeatLost @4 :Bool;
  relayMalfunction @5 :Bool;
  busErrors @6 :UInt32;
  txSent @7 :UInt32;
  rxCount @8 :UInt32;
  noOutputReason @9 :Text;
  gasPressed @10 :Bool;
  brakePressed @11 :Bool;
  canToCanP50Ms @12 :Float32;   # ms, the car frames a command came from received -> it sent (pandad.CanToCan)
  canToCanP99Ms @13 :Float32;
  safetyParam @14 :UInt16;
  safetyRxChecksInvalid @15 :Bool;  # a required message lags or is invalid (the 1 Hz safety tick)
  forwardedCount @16 :UInt32;       # frames forwarded bus 0 <-> 2 (--forward)
}

# What the car port actually put on the bus (openpilot's carOutput), one per carControl.
struct CarOutput {
  actuatorsOutput @0 :CarControl.Actuators;  # accel = ACCEL_COMMAND as encoded (m/s^2, after mapping,
                                             # clipping, 0.01 steps); gb as applied; longControlState
  gasCommand @1 :Float32;     # GAS_COMMAND as encoded (0..2000; -30000 = inactive)
  brakeRequest @2 :Bool;
  accSent @3 :Bool;           # this step sent ACC_CONTROL (50 Hz: every other step holds the last values)
}

# Ground truth of a simulated vehicle (not available on a real car).
struct SimState {
  vehicleIndex @0 :UInt16;
  x @1 :Float64;          # m, front bumper position along the road
  v @2 :Float64;
  a @3 :Float64;
  leadX @4 :Float64;      # m, rear bumper of the vehicle ahead
  leadV @5 :Float64;
  accelCommand @6 :Float64;  # ACCEL_COMMAND the car accepted, m/s^2
  engaged @7 :Bool;
  ignoredFrames @8 :UInt32;  # ACC frames the car rejected (checksum/counter)
  t @9 :Float64;             # s, simulation time
}

struct ProcessTiming {
  name @0 :Text;
  periodMs @1 :Float32;
  lagMs @2 :Float32;
  jitterMs @3 :Float32;     # p99 of |period - nominal|
  jitterP50Ms @4 :Float32;
}

struct ManagerState {
  processes @0 :List(ProcessState);
  struct ProcessState {
    name @0 :Text;
    running @1 :Bool;
    pid @2 :Int32;
    exitCode @3 :Int32;
  }
}

struct InitData {
  version @0 :Text;
  mode @1 :Text;            # sim | device | lockstep | replay
  params @2 :List(KeyValue);
  struct KeyValue {
    key @0 :Text;
    value @1 :Text;
  }
}

struct Event {
  logMonoTime @0 :UInt64;   # ns
  valid @1 :Bool = true;

  union {
    initData @2 :InitData;
    can @3 :List(CanData);
    sendcan @4 :List(CanData);
    carState @5 :CarState;
    radarState @6 :RadarState;
    longitudinalPlan @7 :LongitudinalPlan;
    carControl @8 :CarControl;
    controlsState @9 :ControlsState;
    pandaStates @10 :List(PandaState);
    carParams @11 :CarParams;
    simState @12 :SimState;
    processTiming @13 :ProcessTiming;
    managerState @14 :ManagerState;
    carOutput @15 :CarOutput;
  }
}
