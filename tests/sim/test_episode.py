"""``visible`` counts the part of an expert beyond the image border as hidden."""

import math

import mujoco
import numpy as np
import pytest

from sanet.data.format import CameraInfo
from sanet.sim.episode import ExpertMeter, in_frame_share
from sanet.sim.render import RGBDRenderer
from sanet.sim.scene import expert_group

W, H, FOVY, HEIGHT = 160, 120, 45.0, 5.0
HALF_Y = HEIGHT * math.tan(math.radians(FOVY / 2))  # half the view's height on the floor (m)
HALF_X = HALF_Y * W / H


def scene(x: float, y: float, half: float = 0.5) -> tuple[mujoco.MjModel, CameraInfo]:
    """A square expert at (x, y) on the floor, seen straight down from HEIGHT metres."""
    xml = f"""<mujoco><visual><global offwidth="{W}" offheight="{H}"/></visual><worldbody>
      <camera name="cam" pos="0 0 {HEIGHT}" xyaxes="1 0 0 0 1 0" fovy="{FOVY}"/>
      <geom type="box" size="{half} {half} 0.01" pos="{x} {y} 0" group="{expert_group(0)}"/>
    </worldbody></mujoco>"""
    fy = (H / 2) / math.tan(math.radians(FOVY / 2))
    T = [[1, 0, 0, 0], [0, -1, 0, 0], [0, 0, -1, HEIGHT], [0, 0, 0, 1]]  # OpenCV axes
    cam = CameraInfo(
        width=W,
        height=H,
        fx=fy,
        fy=fy,
        cx=(W - 1) / 2,
        cy=(H - 1) / 2,
        T_world_camera=T,
        observer_cell=[0, 0],
    )
    return mujoco.MjModel.from_xml_string(xml), cam


def measure(x: float, y: float) -> dict:
    model, cam = scene(x, y)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    meter = ExpertMeter(model, 1, cam)
    with RGBDRenderer(model, "cam", W, H) as r:
        _, _, ids = r.render(data)
        return meter.measure(r, data, meter.mask(ids))[0]


@pytest.mark.slow
@pytest.mark.parametrize(
    "x, y, share",
    [
        (0.0, 0.0, 1.0),  # wholly in view
        (HALF_X, 0.0, 0.5),  # half beyond the right border
        (HALF_X + 0.4, 0.0, 0.1),  # 90 % out
        (HALF_X, HALF_Y, 0.25),  # in a corner: a quarter in view
    ],
)
def test_visible_counts_what_lies_beyond_the_border(x, y, share):
    m = measure(x, y)
    assert m["visible"] == pytest.approx(share, abs=0.04)
    assert m["x2"] - m["x1"] > 0  # the box is that of the visible part


@pytest.mark.slow
def test_wholly_out_of_view_is_not_visible():
    assert measure(HALF_X + 1.0, 0.0)["visible"] == 0.0


def test_in_frame_share_counts_the_centred_part():
    wide = np.zeros((40, 40), bool)
    wide[10:30, 15:25] = True  # a 20 x 10 blob, centred
    assert in_frame_share(wide, 2.0) == pytest.approx(1.0)
    assert in_frame_share(wide, 4.0) == pytest.approx(10 * 10 / 200, abs=0.06)
    assert in_frame_share(np.zeros((8, 8), bool), 3.0) == 1.0
