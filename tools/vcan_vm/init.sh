#!/bin/busybox sh
# PID 1 of the vcan VM: modules, host root (9p, read-only) + tmpfs overlay, vcan0, then the command.
/bin/busybox --install -s /bin
export PATH=/bin
mount -t proc proc /proc
mount -t sysfs sys /sys
mount -t devtmpfs dev /dev
for m in $(cat /modules.order); do insmod "/modules/$m" 2>/dev/null || echo "vcan-vm: insmod $m failed"; done
mkdir -p /host /upper /newroot /result
mount -t 9p -o trans=virtio,version=9p2000.L,ro,msize=262144,cache=loose hostroot /host
mount -t tmpfs -o size=256m tmpfs /upper
mkdir -p /upper/up /upper/work
mount -t overlay overlay -o lowerdir=/host,upperdir=/upper/up,workdir=/upper/work /newroot
mount -t 9p -o trans=virtio,version=9p2000.L,msize=262144 result /result
mount -t proc proc /newroot/proc
mount -t sysfs sys /newroot/sys
mount -t devtmpfs dev /newroot/dev
mkdir -p /newroot/dev/shm /newroot/vcan_result
mount -t tmpfs tmpfs /newroot/dev/shm
mount --bind /result /newroot/vcan_result
ip link set lo up
for i in 0 1 2; do ip link add vcan$i type vcan && ip link set up vcan$i; done
chroot /newroot /bin/sh /vcan_result/cmd.sh
rc=$?
echo "$rc" > /result/exit_code
sync
echo "VCAN_VM_EXIT=$rc"
poweroff -f
