"""Stage Mitsuba 3 + Dr.Jit for a GPU machine that cannot reach a package index.

Run here (with network)::

    python bench/peers/stage_mitsuba.py            # writes .gpu/mitsuba.tar.xz

It downloads the ``mitsuba`` and matching ``drjit`` wheels for CPython 3.12,
manylinux x86_64 (``pip download --no-deps --only-binary=:all:``), unpacks them,
deletes what a headless RGB render does not need (the variant extension
modules other than ``scalar_rgb`` and ``cuda_ad_rgb``, C++ headers, CMake and
pkg-config files, type stubs, the ``mitsuba`` command-line binary) and packs
the rest as an xz tarball. Kept: ``mitsuba_alias``, ``mitsuba_ext``, every
``lib*.so``, all plugins (each plugin file holds every variant, so they cannot
be thinned per variant), the Python helpers, the data directory and the
``*.dist-info`` metadata.

On the GPU machine (Python 3.12, ``/tmp/gpu/site`` on ``PYTHONPATH``)::

    mkdir -p /tmp/gpu/site && tar -xJf .gpu/mitsuba.tar.xz -C /tmp/gpu/site
    PYTHONPATH=/tmp/gpu/site python -c "import mitsuba as mi; mi.set_variant('cuda_ad_rgb')"

``.gpu/`` is git-ignored; the tarball is never committed.
"""
from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tarfile
import tempfile
import zipfile
from pathlib import Path

MITSUBA_VERSION = "3.9.1"
DRJIT_VERSION = "1.5.0"  # the version mitsuba 3.9.1 pins (its METADATA: drjit==1.5.0)
KEEP_VARIANTS = ("scalar_rgb", "cuda_ad_rgb")
PLATFORMS = ("manylinux_2_28_x86_64", "manylinux_2_17_x86_64", "manylinux2014_x86_64")
REPO = Path(__file__).resolve().parents[2]


def download_wheels(dest: Path, python_version: str = "3.12") -> list[Path]:
    """Download the two wheels into ``dest`` and return their paths."""
    dest.mkdir(parents=True, exist_ok=True)
    cmd = [sys.executable, "-m", "pip", "download", "--no-deps", "--only-binary=:all:",
           "--python-version", python_version, "--implementation", "cp"]
    for plat in PLATFORMS:
        cmd += ["--platform", plat]
    cmd += ["-d", str(dest), f"mitsuba=={MITSUBA_VERSION}", f"drjit=={DRJIT_VERSION}"]
    subprocess.run(cmd, check=True)
    tag = "cp" + python_version.replace(".", "")
    wheels = sorted(p for p in dest.glob("*.whl")
                    if tag in p.name and (p.name.startswith("mitsuba-") or
                                          p.name.startswith("drjit-")))
    if len(wheels) != 2:
        raise RuntimeError(f"expected a mitsuba and a drjit wheel in {dest}, got {wheels}")
    return wheels


def _is_variant_module(name: str) -> bool:
    """True for ``<variant>.cpython-*.so`` files of mitsuba (not alias/ext/lib*)."""
    if not name.endswith(".so") or name.startswith("lib"):
        return False
    stem = name.split(".")[0]
    return stem.split("_")[0] in ("scalar", "llvm", "cuda")


def prune(site: Path) -> list[str]:
    """Delete what is not needed from the unpacked ``site``; return what went."""
    removed = []

    def rm(p: Path):
        removed.append(str(p.relative_to(site)))
        shutil.rmtree(p) if p.is_dir() else p.unlink()

    mi = site / "mitsuba"
    for p in sorted(mi.iterdir()):
        if p.is_file() and _is_variant_module(p.name) and p.name.split(".")[0] not in KEEP_VARIANTS:
            rm(p)
    for rel in ("mitsuba/include", "mitsuba/cmake", "mitsuba/pkgconfig", "mitsuba/mitsuba",
                "mitsuba/python/test", "drjit/include", "drjit/cmake", "share"):
        if (site / rel).exists():
            rm(site / rel)
    for stub in sorted(site.rglob("*.pyi")):
        rm(stub)
    return removed


def build(out: Path, wheel_dir: Path, python_version: str = "3.12") -> Path:
    """Download, unpack, prune and pack; return the tarball path."""
    wheels = download_wheels(wheel_dir, python_version)
    with tempfile.TemporaryDirectory() as tmp:
        site = Path(tmp) / "site"
        site.mkdir()
        for whl in wheels:
            with zipfile.ZipFile(whl) as z:
                z.extractall(site)
        for so in site.rglob("*.so"):       # zip extraction drops the exec bits
            so.chmod(0o755)
        removed = prune(site)
        out.parent.mkdir(parents=True, exist_ok=True)
        with tarfile.open(out, "w:xz", preset=9) as tar:
            for p in sorted(site.iterdir()):
                tar.add(p, arcname=p.name)
    print(f"removed {len(removed)} paths; wrote {out} ({out.stat().st_size / 2**20:.1f} MiB)")
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=REPO / ".gpu" / "mitsuba.tar.xz")
    ap.add_argument("--wheels", type=Path, default=Path("/tmp/mitsuba_whl"))
    ap.add_argument("--python-version", default="3.12")
    args = ap.parse_args(argv)
    build(args.out, args.wheels, args.python_version)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
