"""Stage Intel Open Image Denoise (``pyoidn``) for the GPU machine, which has no
package registry.

``python -m bench.stage_oidn`` downloads the ``pyoidn`` wheel and its ``cffi``
and ``pycparser`` needs for CPython 3.12 (manylinux x86_64), keeps what a CPU
or CUDA denoise needs (the Python package, the core, CPU and CUDA device
libraries and TBB) and drops the rest (HIP, SYCL, Level Zero and the unified
runtime loader, the command-line tools, CMake files), then packs it as
``.gpu/pyoidn.tar.xz`` (git-ignored). On the GPU machine::

    mkdir -p /tmp/gpu/site && tar -xJf .gpu/pyoidn.tar.xz -C /tmp/gpu/site
"""
from __future__ import annotations

import argparse
import io
import subprocess
import sys
import tarfile
import tempfile
import zipfile
from pathlib import Path

WHEELS = ("pyoidn==2.5.1.0", "cffi", "pycparser")
KEEP_LIBS = ("libOpenImageDenoise.so", "libOpenImageDenoise_core", "libOpenImageDenoise_device_cpu",
             "libOpenImageDenoise_device_cuda", "libtbb.so")


def keep(name: str) -> bool:
    """Whether a wheel member is needed for CPU and CUDA denoising."""
    if name.endswith("/") or "/oidn/bin/" in name or "/cmake/" in name:
        return False
    if "/oidn/lib/" in name:
        return Path(name).name.startswith(KEEP_LIBS)
    return True


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dest", default=".gpu")
    args = ap.parse_args(argv)
    dest = Path(args.dest)
    dest.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        subprocess.run([sys.executable, "-m", "pip", "download", "--no-deps", "--only-binary=:all:",
                        "--python-version", "3.12", "--implementation", "cp",
                        "--platform", "manylinux_2_17_x86_64", "--platform", "manylinux2014_x86_64",
                        "--platform", "manylinux_2_28_x86_64", "-d", tmp, *WHEELS], check=True)
        out = dest / "pyoidn.tar.xz"
        part = out.with_suffix(".part")
        with tarfile.open(part, "w:xz") as tf:
            for wheel in sorted(Path(tmp).glob("*.whl")):
                with zipfile.ZipFile(wheel) as zf:
                    for info in zf.infolist():
                        if not keep(info.filename):
                            continue
                        ti = tarfile.TarInfo(info.filename)
                        data = zf.read(info)
                        ti.size = len(data)
                        ti.mode = 0o755 if ".so" in info.filename else 0o644
                        tf.addfile(ti, io.BytesIO(data))
        part.replace(out)
    print(f"{out}: {out.stat().st_size / 2 ** 20:.1f} MiB")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
