"""Reading the PNG figures the tool writes: decoded pixels, and how many are of a given colour."""

import io

import numpy as np

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def decode(png: bytes) -> np.ndarray:
    """RGBA pixels in [0, 1], (height, width, 4), of PNG bytes (raises if they are not a PNG)."""
    import matplotlib.image

    assert png[:8] == PNG_SIGNATURE
    return matplotlib.image.imread(io.BytesIO(png), format="png")


def ink(image: np.ndarray) -> float:
    """The fraction of pixels that are not (near) white."""
    return float(np.mean(np.any(image[..., :3] < 0.9, axis=-1)))


def colour_pixels(image: np.ndarray, hex_colour: str, tol: float = 0.02) -> int:
    """Pixels within ``tol`` of ``hex_colour`` ("#rrggbb") in each channel."""
    rgb = np.array([int(hex_colour[i : i + 2], 16) / 255 for i in (1, 3, 5)])
    return int(np.sum(np.all(np.abs(image[..., :3] - rgb) < tol, axis=-1)))
