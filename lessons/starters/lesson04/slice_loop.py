"""Lesson 4, exercise 2: the slice loop of half-angle slicing.

For each slice ``i``, in the order the light meets them:

a. the **eye pass** (``draw_slice``) composites slice ``i`` into the eye
   buffer, lit by the light buffer: the light that reached slice ``i``;
b. the **light pass** (``draw_slice_light_view``) attenuates that light by
   slice ``i``, for slice ``i + 1``.

A slice is lit by the slices before it only. And no pass may read the buffer
it writes: on a GPU the threads of a pass run at once, and a texel one thread
reads may already be overwritten by another (the blur of lesson 7 reads its
neighbours). So there are two light buffers: a light pass reads one and
writes the other, and then they swap ("ping-pong").

Check it: ``volgi lesson check 4 .`` in this folder. The check runs your loop
on buffers that record what each pass read, then inside the real renderer.
"""


def slice_loop(n_slices, draw_slice, draw_slice_light_view, eye, light):
    """Run the eye and light passes of ``n_slices`` slices.

    Parameters
    ----------
    n_slices : int
        Slice count, >= 1.
    draw_slice : callable
        ``draw_slice(i, light_buffer, eye) -> eye``: composites slice ``i``,
        lit by ``light_buffer``; returns the new eye buffer.
    draw_slice_light_view : callable
        ``draw_slice_light_view(i, src, dst) -> None``: reads the light in
        ``src``, writes the light behind slice ``i`` into ``dst``.
    eye : object
        The eye buffer before slice 0.
    light : pair of buffers
        ``light[0]`` holds the light reaching slice 0; ``light[1]`` holds garbage.

    Returns
    -------
    object
        The eye buffer after the last slice.
    """
    # TODO
    raise NotImplementedError("slice_loop")
