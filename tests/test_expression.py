"""Reference expressions: arithmetic in t only."""

import numpy as np
import pytest

from nlmpc_mj.config.expression import ExpressionError, compile_expression


def test_evaluates_vectorised():
    f = compile_expression("0.5*sin(2*pi*t/10) + 1 - -t**2")
    t = np.array([0.0, 2.5, 5.0])
    np.testing.assert_allclose(f(t), 0.5 * np.sin(2 * np.pi * t / 10) + 1 + t**2)


def test_constant_broadcasts():
    assert compile_expression("0.2")(np.zeros(4)).shape == (4,)
    assert compile_expression("2")(np.zeros(3)).tolist() == [2.0, 2.0, 2.0]  # an integer constant, as a float


@pytest.mark.parametrize(
    "text", ["__import__('os')", "t.real", "open('x')", "[1, 2]", "t if t else 1", "sin(t, 2)", "1 +"]
)
def test_rejects_everything_else(text):
    with pytest.raises(ExpressionError):
        compile_expression(text)
