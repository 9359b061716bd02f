"""The remedies' bad input: each a one-line error naming its key, exit status 2, nothing written."""

import subprocess
import sys

import pytest

BAD = [
    (['estimator.type="kalman"'], "estimator.type", "unknown type 'kalman'; valid: none, ekf, mhe"),
    (['estimator.type="ekf"', 'estimator.estimate=["mass_scale"]'], "estimator.estimate", "no parameter 'mass_scale'"),
    (
        ['estimator.type="ekf"', 'estimator.estimate=["track_width_scale", "track_width_scale"]'],
        "estimator.estimate",
        "lists a parameter twice",
    ),
    (['estimator.estimate=["track_width_scale"]'], "estimator.estimate", "needs an estimator"),
    (
        ['estimator.type="ekf"', "estimator.measurement_std=[0.01, -0.01, 0.01]"],
        "estimator.measurement_std",
        "must be > 0",
    ),
    (["estimator.encoder_std=-0.1"], "estimator.encoder_std", "must be >= 0.0"),
    (["estimator.parameter_std=-1"], "estimator.parameter_std", "must be >= 0.0"),
    (['estimator.type="mhe"', "estimator.horizon=0"], "estimator.horizon", "must be >= 1"),
    (['estimator.type="ekf"', "estimator.horizon=5"], "estimator.horizon", "needs estimator.type = 'mhe', not 'ekf'"),
    (["controller.delay_compensation=true"], "controller.delay_compensation", "needs controller.assumed_delay"),
    (
        ["controller.delay_compensation=true", "controller.assumed_delay=-0.05"],
        "controller.assumed_delay",
        "must be >= 0.0",
    ),
    (["plant.mismatch.encoder_noise_std=-1"], "plant.mismatch.encoder_noise_std", "must be >= 0.0"),
    (['controller.model="dynamic"', 'controller.type="samson"'], "controller.model", "dynamic"),
]


@pytest.mark.parametrize(("overrides", "key", "fragment"), BAD)
def test_bad_remedy_settings_are_one_line_errors(tmp_path, overrides, key, fragment):
    args = [a for o in overrides for a in ("--set", o)]
    out = tmp_path / "out"
    done = subprocess.run(
        [sys.executable, "-m", "nlmpc_mj.cli", "run", "paper/fig07_exponential", *args, "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 2, done.stderr
    assert done.stderr.startswith("error: --set ") and done.stderr.count("\n") == 1
    assert key in done.stderr and fragment in done.stderr
    assert not out.exists()
