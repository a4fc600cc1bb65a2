"""Lesson 10, exercise: the light pass as a Warp kernel.

Lesson 4's light pass, ``D_{i+1} = D_i (1 - alpha_i)`` for every texel of the
light buffer, is a loop over texels that do not talk to each other: on a GPU,
one thread per texel. NVIDIA Warp compiles a Python function marked
``@wp.kernel`` for the GPU (and for the CPU: the same kernel runs on Warp's
``cpu`` device, which is how it is checked here). ``wp.tid()`` is the
thread's texel ``q``. Inside a kernel you may call Warp functions
(``@wp.func``), such as the project's own trilinear sampler and opacity
(``gpu_warp/sampling.py: trilinear``, ``gpu_warp/transfer.py: opacity``).

Per texel ``q``, the light ray crosses slice ``i`` (the plane ``dot(h, x) =
s_i``) at grid coordinates ``g0[q] + s_i * gs[q]`` (``vec3`` in x, y, z
order); it is inside the volume's box while ``s_range[q][0] <= s_i <=
s_range[q][1]``. The light passes through ``ds`` of medium per slice.

The host loop launches the kernel once per slice, reading one buffer and
writing the other, then swaps them: the ping-pong of lesson 4, now for real.

Check it: ``volgi lesson check 10 .`` in this folder.
"""
from gpu_warp.device import init_warp
from gpu_warp.sampling import trilinear  # noqa: F401  (a wp.func you may call)
from gpu_warp.transfer import opacity  # noqa: F401  (a wp.func you may call)

wp = init_warp()


@wp.kernel
def light_pass_kernel(sigma: wp.array3d(dtype=float), g0: wp.array(dtype=wp.vec3),
                      gs: wp.array(dtype=wp.vec3), s_range: wp.array(dtype=wp.vec2d),
                      s_i: wp.float64, ds: float, src: wp.array(dtype=float),
                      dst: wp.array(dtype=float)):
    """One texel of the light pass of slice ``i``: the light behind the slice,
    written to ``dst[q]`` from ``src[q]`` (every ``q`` written)."""
    q = wp.tid()
    # TODO: write dst[q]. (The starter copies the light unchanged: no shadows.)
    dst[q] = src[q]


def light_sweep(launch, n_slices, buffers, record):
    """Launch the light pass of every slice with ping-pong buffers.

    Parameters
    ----------
    launch : callable
        ``launch(i, src, dst)`` runs your kernel for slice ``i``.
    n_slices : int
    buffers : pair of Warp arrays
        ``buffers[0]`` holds the light reaching slice 0; ``buffers[1]`` garbage.
    record : callable
        ``record(i, buffer)``: call it with the light after slice ``i``.
    """
    # TODO
    raise NotImplementedError("light_sweep")
