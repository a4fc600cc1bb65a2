"""Lesson 4, exercise 2, worked: the slice loop with ping-pong light buffers."""


def slice_loop(n_slices, draw_slice, draw_slice_light_view, eye, light):
    """Eye pass of slice ``i`` from ``src`` (the light before slice ``i``), then
    the light pass from ``src`` into ``dst``, then swap: the next slice reads
    what this one wrote, and no pass reads what it writes."""
    src, dst = light
    for i in range(n_slices):
        eye = draw_slice(i, src, eye)
        draw_slice_light_view(i, src, dst)
        src, dst = dst, src
    return eye
