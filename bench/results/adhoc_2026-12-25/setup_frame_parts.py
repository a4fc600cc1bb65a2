"""setup_frame and its parts, timed alone (timeit): cloud 16^3, 8x8, 8 slices, warp-cpu.

``python bench/results/adhoc_2026-12-25/setup_frame_parts.py`` (2026-12-25: 340 us a call;
setup_slicing 58 us, camera_frame 20 us, a vector field 2.3 us), then cProfile of 500 calls.
"""
import time, timeit
import numpy as np
import measure
from bench.scale import cloud, nudged
from volgi.transfer_functions import prepare_medium
from volgi.camera import camera_frame
from volgi.frame import setup_slicing
import gpu_warp.frame as F
from gpu_warp.rays import camera_params
import warp as wp
sc = cloud(16, 8, slices=8, light_buffer=8)
med = prepare_medium(sc)
cam = camera_frame(sc.camera)
sl = setup_slicing(sc, med, 8, None, True, cam.forward)
def t(name, fn, n=2000):
    fn()
    dt = timeit.timeit(fn, number=n) / n * 1e6
    print(f"{name:28s} {dt:8.1f} us")
t("setup_frame", lambda: F.setup_frame(sc, med, 8))
t("camera_frame", lambda: camera_frame(sc.camera))
t("setup_slicing", lambda: setup_slicing(sc, med, 8, None, True, cam.forward))
t("camera_params", lambda: camera_params(sc.camera, wp.float64, cam))
t("_light_frame_params", lambda: F._light_frame_params(sl))
t("FrameConsts()", lambda: F.FrameConsts())
t("_v64", lambda: F._v64(med.box_min))
t("_v32", lambda: F._v32(sc.light.direction))
t("wp.vec3d", lambda: wp.vec3d(1.0, 2.0, 3.0))
fc = F.FrameConsts()
def setf(): fc.bmin = wp.vec3d(1.0, 2.0, 3.0)
t("struct field set", setf)
t("med.voxel_size", lambda: med.voxel_size)
t("med.extinction", lambda: med.extinction)
t("sc.medium.transport_colour", lambda: sc.medium.transport_colour)
lp = F._light_frame_params(sl)
cp_ = camera_params(sc.camera, wp.float64, cam)
def s1(): fc.light = lp
def s2(): fc.camera = cp_
t("fc.light = struct", s1)
t("fc.camera = struct", s2)
def s3(): fc.s_min, fc.dh = sl.s_min, sl.dh
t("two float fields", s3)
t("fc.n_slices int", lambda: setattr(fc, "n_slices", 8))
import cProfile, pstats
pr = cProfile.Profile(); pr.enable()
for _ in range(500): F.setup_frame(sc, med, 8)
pr.disable()
pstats.Stats(pr).sort_stats("tottime").print_stats(12)
