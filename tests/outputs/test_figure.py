"""The run's figure.png: states, inputs and the x-y path, decoded and checked."""

import numpy as np
from pngs import colour_pixels, decode, ink

from nlmpc_mj.outputs.figure import figure_png


def test_the_run_figure_is_an_11_by_6_5_inch_png_at_110_dpi_with_every_curve(paper_run):
    """Fig. 7: the states in C0-C2, the inputs in C3 (red), the path in C0, start and end markers."""
    image = decode(figure_png(paper_run("fig07_exponential")))
    assert image.shape == (715, 1210, 4)
    assert 0.02 < ink(image) < 0.5
    left, right = image[:, :660], image[:, 660:]  # time plots on the left (width ratio 1.3 : 1), path on the right
    for colour, least in (("#1f77b4", 100), ("#ff7f0e", 100), ("#2ca02c", 300), ("#d62728", 1000)):  # x y theta u,w
        assert colour_pixels(left, colour) > least, colour
        assert colour_pixels(right, colour) == 0 or colour == "#1f77b4", colour
    assert colour_pixels(right, "#1f77b4") > 500  # the x-y path (measured 873 px)


def test_solver_failures_are_marked_on_the_input_plot(paper_run):
    """The linearised MPC with a terminal constraint fails all 200 QPs: black crosses on the u plot."""
    failed = decode(figure_png(paper_run("linearised_tracking_terminal_constraint")))
    clean = decode(figure_png(paper_run("fig10_tracking_linearised")))
    black = [colour_pixels(im[:, :660], "#000000", tol=0.1) for im in (failed, clean)]
    assert black[0] > black[1] + 500
    assert np.isfinite(failed).all()
