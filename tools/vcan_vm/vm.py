"""The vcan VM harness: build a tiny kernel + initramfs once, then run commands in QEMU (TCG).

    python -m tools.vcan_vm.vm build           # apt-get download the kernel, make build/vcan_vm/
    python -m tools.vcan_vm.vm run -- CMD ...  # run CMD inside, in this directory and environment
    python -m tools.vcan_vm.vm check           # can it run here? (prints why not)

The kernel is Debian bookworm's (the package linux-image-amd64 depends on), downloaded with
`apt-get download` and unpacked, never installed. Its uncompressed ELF vmlinux boots by PVH
(faster than bzImage under TCG). Root is the host filesystem over virtio-9p, read-only, with a
tmpfs overlay; vcan0 is up. The exit code comes back through a small writable 9p share.
"""
from __future__ import annotations

import argparse
import gzip
import io
import lzma
import os
import shlex
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
BUILD = REPO / "build" / "vcan_vm"
MODULES = ["virtio_pci", "virtio_rng", "9pnet_virtio", "9p", "overlay", "can", "can_raw", "can_bcm", "can_dev",
           "vcan"]
MEMORY_MB = 512
XZ_MAGIC = b"\xfd7zXZ\x00"


def _run(cmd: list[str], **kw) -> str:
  return subprocess.run(cmd, check=True, capture_output=True, text=True, **kw).stdout


def kernel_package() -> str:
  """The kernel package linux-image-amd64 depends on (apt's lists are refreshed once if needed)."""
  for attempt in range(2):
    try:
      out = _run(["apt-cache", "depends", "linux-image-amd64"])
    except subprocess.CalledProcessError:
      out = ""
    for line in out.splitlines():
      line = line.strip()
      if line.startswith("Depends: linux-image-"):
        return line.split()[-1]
    if attempt == 0:
      subprocess.run(["apt-get", "update", "-qq"], check=False, capture_output=True)
  raise RuntimeError("apt-cache: linux-image-amd64 has no linux-image-* dependency, even after apt-get update")


def _module_index(root: Path) -> dict[str, Path]:
  return {p.name.removesuffix(".ko").replace("-", "_"): p for p in root.rglob("*.ko")}


def _depends(ko: Path) -> list[str]:
  data = ko.read_bytes()
  i = data.find(b"depends=")
  if i < 0:
    return []
  raw = data[i + len(b"depends="):data.index(b"\0", i)].decode()
  return [d.replace("-", "_") for d in raw.split(",") if d]


def module_load_order(index: dict[str, Path], wanted: list[str]) -> list[str]:
  """Wanted modules with their dependencies, each after what it depends on (built-ins skipped)."""
  order: list[str] = []

  def visit(name: str) -> None:
    if name in order or name not in index:
      return
    for dep in _depends(index[name]):
      visit(dep)
    order.append(name)

  for m in wanted:
    visit(m)
  return order


def extract_vmlinux(bzimage: Path) -> bytes:
  data = bzimage.read_bytes()
  start = data.find(XZ_MAGIC)
  if start < 0:
    raise RuntimeError(f"{bzimage}: no xz payload found")
  return lzma.LZMADecompressor(format=lzma.FORMAT_XZ).decompress(data[start:])


def _cpio(entries: list[tuple[str, int, bytes]]) -> bytes:
  """A newc cpio archive of (path, mode, data)."""
  out = io.BytesIO()
  for ino, (name, mode, data) in enumerate([*entries, ("TRAILER!!!", 0, b"")], start=1):
    nb = name.encode() + b"\0"
    hdr = "070701" + "".join(f"{x:08x}" for x in (ino, mode, 0, 0, 1, 0, len(data), 0, 0, 0, 0, len(nb), 0))
    out.write(hdr.encode() + nb)
    out.write(b"\0" * (-(110 + len(nb)) % 4))
    out.write(data)
    out.write(b"\0" * (-len(data) % 4))
  return out.getvalue()


def _inputs_stamp() -> str:
  """What the cached image was built from: the init script and the module list."""
  import hashlib
  h = hashlib.sha256(Path(__file__).with_name("init.sh").read_bytes())
  h.update(" ".join(MODULES).encode())
  return h.hexdigest()[:16]


def build(force: bool = False) -> Path:
  """Make build/vcan_vm/{vmlinux, initramfs.cpio.gz}; cached until init.sh or MODULES change."""
  vmlinux, initrd, stamp = BUILD / "vmlinux", BUILD / "initramfs.cpio.gz", BUILD / "inputs.stamp"
  fresh = stamp.exists() and stamp.read_text().strip() == _inputs_stamp()
  if vmlinux.exists() and initrd.exists() and fresh and not force:
    return BUILD
  BUILD.mkdir(parents=True, exist_ok=True)
  pkg = kernel_package()
  with tempfile.TemporaryDirectory() as td:
    td = Path(td)
    _run(["apt-get", "download", pkg], cwd=td)
    deb = next(td.glob("linux-image-*.deb"))
    _run(["dpkg-deb", "-x", str(deb), str(td / "x")])
    kver = next((td / "x" / "lib" / "modules").iterdir()).name
    vmlinux.write_bytes(extract_vmlinux(next((td / "x" / "boot").glob("vmlinuz-*"))))
    index = _module_index(td / "x" / "lib" / "modules" / kver)
    order = module_load_order(index, MODULES)
    busybox = Path(shutil.which("busybox") or "/bin/busybox")
    entries = [(d, 0o40755, b"") for d in ("bin", "proc", "sys", "dev", "modules", "tmp")]
    entries.append(("bin/busybox", 0o100755, busybox.read_bytes()))
    entries.append(("init", 0o100755, (Path(__file__).with_name("init.sh")).read_bytes()))
    entries.append(("modules.order", 0o100644, "\n".join(f"{m}.ko" for m in order).encode() + b"\n"))
    entries += [(f"modules/{m}.ko", 0o100644, index[m].read_bytes()) for m in order]
    initrd.write_bytes(gzip.compress(_cpio(entries), compresslevel=6))
    (BUILD / "kernel.txt").write_text(f"{pkg} {kver}\nmodules: {' '.join(order)}\n")
  stamp.write_text(_inputs_stamp() + "\n")
  return BUILD


def problems() -> list[str]:
  """Why the VM cannot run here (empty list: it can)."""
  out = []
  if shutil.which("qemu-system-x86_64") is None:
    out.append("qemu-system-x86_64 not installed (apt-get install qemu-system-x86)")
  if shutil.which("busybox") is None:
    out.append("busybox not installed (apt-get install busybox-static)")
  if not (BUILD / "vmlinux").exists() and shutil.which("apt-get") is None:
    out.append("no kernel built and no apt-get to download one")
  return out


def run(cmd: list[str], timeout_s: float = 600.0, cwd: Path | None = None) -> int:
  """Run `cmd` in the VM with this cwd and environment; returns its exit code."""
  build()
  cwd = Path(cwd or os.getcwd()).resolve()
  with tempfile.TemporaryDirectory(prefix="vcan-vm-") as share:
    share = Path(share)
    env = "".join(f"export {k}={shlex.quote(v)}\n" for k, v in os.environ.items()
                  if k.isidentifier() and k not in ("PWD", "OLDPWD", "SHLVL", "_"))
    (share / "cmd.sh").write_text(f"{env}export LONGPILOT_IN_VCAN_VM=1\ncd {shlex.quote(str(cwd))}\n"
                                  f"{shlex.join(cmd)}\n")
    qemu = ["qemu-system-x86_64", "-machine", "pc", "-accel", "tcg", "-cpu", "max", "-smp", "1",
            "-m", str(MEMORY_MB), "-nographic", "-no-reboot", "-net", "none",
            "-kernel", str(BUILD / "vmlinux"), "-initrd", str(BUILD / "initramfs.cpio.gz"),
            "-append", "console=ttyS0 quiet loglevel=3 panic=-1 rdinit=/init",
            "-fsdev", "local,id=hostroot,path=/,security_model=none,readonly=on,multidevs=remap",
            "-device", "virtio-9p-pci,fsdev=hostroot,mount_tag=hostroot",
            "-fsdev", f"local,id=result,path={share},security_model=none",
            "-device", "virtio-9p-pci,fsdev=result,mount_tag=result",
            "-device", "virtio-rng-pci"]
    try:
      proc = subprocess.run(qemu, timeout=timeout_s, stdin=subprocess.DEVNULL)
    except subprocess.TimeoutExpired:
      print(f"vcan-vm: timed out after {timeout_s:.0f} s", file=sys.stderr)
      return 124
    rc_file = share / "exit_code"
    if rc_file.exists():
      return int(rc_file.read_text().strip() or 1)
    print(f"vcan-vm: no exit code came back (qemu exited {proc.returncode})", file=sys.stderr)
    return 1


def main(argv: list[str] | None = None) -> int:
  ap = argparse.ArgumentParser(prog="vcan_vm", description=__doc__,
                               formatter_class=argparse.RawDescriptionHelpFormatter)
  sub = ap.add_subparsers(dest="what", required=True)
  b = sub.add_parser("build")
  b.add_argument("--force", action="store_true")
  r = sub.add_parser("run")
  r.add_argument("--timeout", type=float, default=600.0)
  r.add_argument("cmd", nargs=argparse.REMAINDER)
  sub.add_parser("check")
  a = ap.parse_args(argv)
  if a.what == "build":
    print(build(a.force))
    return 0
  if a.what == "check":
    p = problems()
    print("ok" if not p else "\n".join(p))
    return 0 if not p else 1
  cmd = a.cmd[1:] if a.cmd and a.cmd[0] == "--" else a.cmd
  if not cmd:
    ap.error("run: give a command after --")
  return run(cmd, a.timeout)


if __name__ == "__main__":
  raise SystemExit(main())
