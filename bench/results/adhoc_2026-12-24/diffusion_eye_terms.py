import inspect, numpy as np
import cpu_reference.diffusion as cd
from bench.orders import scene_and_medium, depth_references
from volgi.render import render
from volgi.transfer_functions import prepare_medium
src = inspect.getsource(cd.eye_march)
old = '''            S = np.maximum(S + 3.0 * g * Ew, 0.0)'''
new = '''            S = np.maximum(S + 3.0 * g * Ew, 0.0)
        if eye == "lobe":
            F = [trilinear(xpn, flux_f[k], grid.shape, *gc, channels=3) for k in range(3)]
            Fn = np.sqrt(sum(f * f for f in F))
            Ew = sum(-d[on][:, k:k + 1] * F[k] for k in range(3))
            gl = np.where(S > 0, np.minimum(Fn / np.where(S > 0, S, 1.0), 1.0), 0.0)
            cos = np.where(Fn > 0, Ew / np.where(Fn > 0, Fn, 1.0), 0.0)
            h = g * gl
            den = 1.0 + h * h - 2.0 * h * cos
            S = S * (1.0 - h * h) / (den * np.sqrt(den))'''
assert old in src
exec(src.replace(old, new), cd.__dict__)
for name in ("blob_front", "blob_back", "blob_side", "wax_front", "wax_back", "cloud", "sphere", "slab", "head_no_ambient", "frog_no_ambient"):
    sc, med = scene_and_medium(name, 32)
    med = prepare_medium(sc) if med is None else med
    ref = np.asarray(depth_references(sc, med, "warp-cpu", 0.004, 65536)["full"].image, np.float64)
    sh = np.asarray(render(sc, "shadowed", "numpy", medium=med).image, np.float64)
    out = []
    for eye in ("p1", "isotropic", "lobe"):
        ms, _ = cd.multiple_scattering(sc, med, eye=eye)
        img = sh + ms
        out.append(f"{eye}: {np.linalg.norm(img-ref)/np.linalg.norm(ref):.3f} ({img.sum()/ref.sum():.3f})")
    print(f"{name:16s}", *out, flush=True)
