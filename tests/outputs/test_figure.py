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


def _lines(fig, ylabel: str) -> dict[str, object]:
    (ax,) = [ax for ax in fig.axes if ax.get_ylabel() == ylabel]
    return {line.get_label(): line for line in ax.get_lines()}


def test_on_the_mujoco_plant_the_input_plots_show_what_the_chassis_achieved():
    """Fig. 7 in MuJoCo for 2 s: the "achieved" lines of the u and w plots are the plant's own achieved velocity
    (from MuJoCo's qvel, collected by the plant's velocity_log: an independent computation from the figure's
    pose differences), step by step, within the chassis' tilt (measured 1.7 mm/s and 0.012 rad/s at most, while
    w is commanded at -3 rad/s and the wheels skid)."""
    from nlmpc_mj import load_config, make_controller, make_plant, make_reference, simulate
    from nlmpc_mj.loggers import NullLogger
    from nlmpc_mj.outputs.figure import figure

    cfg = load_config("mujoco/fig07_exponential", ["duration=2.0"])
    reference = make_reference(cfg.reference, cfg.duration + 5.0)
    plant = make_plant(cfg)
    plant.velocity_log = []
    result = simulate(cfg, plant, make_controller(cfg, reference), reference, NullLogger())
    plant.flush()
    achieved = np.concatenate([a for _, a in plant.velocity_log])
    fig = figure(result)
    for col, (ylabel, tolerance) in enumerate((("u [m/s]", 0.005), ("w [rad/s]", 0.03))):
        lines = _lines(fig, ylabel)
        assert {"commanded", "achieved (chassis)", "bounds"} <= set(lines)
        line = lines["achieved (chassis)"]
        np.testing.assert_array_equal(line.get_xdata(), result.times[1:])
        assert len(line.get_ydata()) == len(achieved) == round(cfg.duration / plant.timestep)
        np.testing.assert_allclose(line.get_ydata(), achieved[:, col], atol=tolerance)
        # the commanded line is the held command, not the achieved one
        commanded = lines["commanded"].get_ydata()[:-1]
        np.testing.assert_array_equal(commanded, np.array(result.control.command)[:, col])


def test_on_the_kinematic_plant_only_the_commanded_inputs_are_drawn(paper_run):
    from nlmpc_mj.outputs.figure import figure

    fig = figure(paper_run("fig07_exponential"))
    assert "achieved (chassis)" not in _lines(fig, "u [m/s]") and "achieved (chassis)" not in _lines(fig, "w [rad/s]")
