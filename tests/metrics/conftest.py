import cv2
import pytest
from skimage import data


def _bgr(side):
    rgb = cv2.resize(data.astronaut(), (side, side), interpolation=cv2.INTER_AREA)
    return cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)


@pytest.fixture(scope="session")
def photo():
    """A textured real photo, 256x256 BGR uint8."""
    return _bgr(256)


@pytest.fixture(scope="session")
def big_photo():
    """320x320 BGR uint8, from which shifted 240x240 windows are cut."""
    return _bgr(320)
