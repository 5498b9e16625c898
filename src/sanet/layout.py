"""Array layouts shared by layers that must not import each other (data and model).

Imports nothing, so the ONNX Runtime path (which must not load torch) can read it.
"""

# The per-frame box-geometry features of a calibrated (sanet+) sample, in order: computed by
# the data layer (sanet.data.geometry.box_geometry), read by the network
# (sanet.model.geometry.GeometryEncoder).
GEOMETRY_FEATURES = (
    "px", "py", "pz",  # median foreground world point, pushed by surface_offset (m)
    "rx", "ry", "rz",  # the same point before the push (m)
    "fx", "fy",  # floor contact of the box's bottom centre (m; 0 if none)
    "p_valid", "f_valid",  # 1 where the two estimates exist
    "fg_frac", "depth_frac",  # foreground share of the box; valid-depth share of the foreground
    "range",  # camera distance of the median point (metres / 8)
    "bu", "bv", "bw", "bh",  # box centre and size (fractions of the image)
    "cx", "cy", "cz",  # camera position (m)
    # optical flow of the foreground from the previous crop (0 for the first frame): mean
    # horizontal and vertical flow and mean magnitude (crop pixels / 2). A robot turning on
    # the spot moves no point of its track, but its near side flows right in the image
    # when it turns left (counter-clockwise seen from above) and left when it turns right.
    "flow_u", "flow_v", "flow_mag",
)  # fmt: skip
NUM_GEOMETRY = len(GEOMETRY_FEATURES)
