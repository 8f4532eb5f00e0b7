"""The WH cell: kinematics, the blob detector, the range finders, noise and fault detection."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from course_lib.core.servo import SensorFault
from course_lib.vision import blobs
from course_lib.wh import cell as wh


@pytest.fixture(scope="module")
def cell():
    c = wh.WHCell(seed=3)
    yield c
    c.close()


@pytest.fixture(autouse=True)
def at_reference(cell):
    cell.place(cell.reference)
    yield
    for i in range(2):
        cell.hide_blob(i, False)
    for k in range(4):
        cell.kill_range_finder(k, False)


def translation(x=0.0, y=0.0, z=0.0):
    T = np.eye(4)
    T[:3, 3] = (x, y, z)
    return T


# ---------------------------------------------------------------- Cartesian motions


angles = st.floats(-1.4, 1.4)
lengths = st.floats(-0.05, 0.05)


@given(st.tuples(angles, angles, angles, lengths, lengths, lengths))
def test_motion_transform_matches_scipy_and_round_trips(m):
    T = wh.motion_to_transform(m)
    R = Rotation.from_euler("xyz", m[:3]).as_matrix()  # extrinsic x-y-z: Rz·Ry·Rx
    assert np.allclose(T[:3, :3], R, atol=1e-12)
    assert np.allclose(T[:3, 3], m[3:])
    assert np.allclose(wh.transform_to_motion(T), m, atol=1e-9)


@given(st.tuples(angles, angles, angles, lengths, lengths, lengths))
def test_motion_between_undoes_the_motion(m):
    T0 = wh.motion_to_transform([0.3, -0.2, 0.1, 0.5, 0.1, 0.4])
    T1 = T0 @ wh.motion_to_transform(m)
    assert np.allclose(wh.motion_between(T0, T1), m, atol=1e-9)
    assert np.allclose(wh.invert(T1) @ T1, np.eye(4), atol=1e-12)


def test_bad_motions_are_rejected():
    with pytest.raises(ValueError, match="6 finite numbers"):
        wh.motion_to_transform([0, 0, 0])
    with pytest.raises(ValueError, match="6 finite numbers"):
        wh.motion_to_transform([0, 0, np.nan, 0, 0, 0])
    with pytest.raises(ValueError, match="4×4"):
        wh.transform_to_motion(np.eye(3))


def test_reference_pose_faces_the_oru(cell):
    dist, angle = wh.pose_error(cell.pose(), cell.reference)
    assert dist < 1e-6 and angle < 1e-6
    # the approach axis (tcp z) points along world +X, towards the face
    assert np.allclose(cell.reference[:3, 2], [1, 0, 0])
    lo, hi = cell.model.jnt_range.T
    assert np.all(cell.q_reference > lo) and np.all(cell.q_reference < hi)
    assert abs(cell.q_reference[4]) > math.radians(20)  # far from the wrist singularity


def test_executed_motion_matches_the_command(cell):
    rng = np.random.default_rng(0)
    for _ in range(10):
        m = np.r_[np.radians(rng.uniform(-0.3, 0.3, 3)), rng.uniform(-0.5e-3, 0.5e-3, 3)]
        commanded = cell.pose() @ wh.motion_to_transform(m)
        dist, angle = wh.pose_error(cell.move(m), commanded)
        assert dist < 5e-3 and angle < 1e-3  # mm, degrees


def test_unreachable_pose_raises(cell):
    with pytest.raises(ValueError, match="out of reach"):
        cell.solve_ik(translation(3.0, 0, 0.5) @ cell.reference, cell.q_reference)


def test_config_validation():
    with pytest.raises(ValueError, match="width"):
        wh.WHCellConfig(width=0)
    with pytest.raises(ValueError, match="standoff_mm"):
        wh.WHCellConfig(standoff_mm=40.0)
    with pytest.raises(ValueError, match="image_px"):
        wh.NoiseModel(image_px=-0.1)


# ---------------------------------------------------------------- blob detector


def discs(centres, radius, shape=(120, 160), supersample=8, bright=210, dark=10):
    """Grey image of anti-aliased dark discs (coverage by supersampling): exact centroids."""
    h, w = shape
    ys = (np.arange(h * supersample) + 0.5) / supersample - 0.5
    xs = (np.arange(w * supersample) + 0.5) / supersample - 0.5
    X, Y = np.meshgrid(xs, ys)
    cover = np.zeros_like(X)
    for cx, cy in centres:
        cover = np.maximum(cover, (X - cx) ** 2 + (Y - cy) ** 2 <= radius**2)
    cover = cover.reshape(h, supersample, w, supersample).mean(axis=(1, 3))
    return np.round(bright - (bright - dark) * cover).astype(np.uint8)


@settings(max_examples=25)
@given(
    st.floats(15, 65),
    st.floats(15, 105),
    st.floats(95, 145),
    st.floats(15, 105),
    st.floats(3.0, 8.0),
)
def test_centroids_are_subpixel_exact_and_ordered(x1, y1, x2, y2, r):
    found = blobs.detect(discs([(x2, y2), (x1, y1)], r))
    assert found.ok
    assert np.abs(found.points - [(x1, y1), (x2, y2)]).max() < 0.03  # left blob first


def test_rgb_input_and_bad_shapes():
    image = discs([(40, 60), (120, 60)], 6)
    rgb = np.repeat(image[..., None], 3, axis=2)
    assert np.allclose(blobs.detect(rgb).points, blobs.detect(image).points)
    with pytest.raises(ValueError, match="image must be"):
        blobs.detect(np.zeros((4, 4, 2)))


def test_faulty_blob_images_are_reported():
    assert blobs.detect(discs([(40, 60)], 6)).status == blobs.LOST
    merged = blobs.detect(discs([(70, 60), (80, 60)], 6))
    assert merged.status == blobs.MERGED and "merged" in merged.message
    cut = blobs.detect(discs([(2, 60), (120, 60)], 6))
    assert cut.status == blobs.LOST and "border" in cut.message
    assert blobs.detect(discs([(30, 60), (80, 60), (130, 60)], 6)).status == blobs.SPURIOUS
    missing = blobs.detect(discs([(40, 60)], 6))
    assert np.isnan(missing.points[1]).all()
    assert np.allclose(blobs.fill_missing(missing, (120, 160)), [missing.points[0]] * 2)


def test_blob_config_validation():
    with pytest.raises(ValueError, match="max_elongation"):
        blobs.BlobConfig(max_elongation=1.0)
    with pytest.raises(ValueError, match="threshold"):
        blobs.BlobConfig(threshold=300)


def test_rendered_blobs_match_the_pinhole_projection(cell):
    """The blob centroids in the rendered images lie where a pinhole model projects the blobs."""
    m, d = cell.model, cell.data
    points = cell.read(noise=False).points
    for c, name in enumerate(wh.CAMERAS):
        cam = m.camera(name)
        R, pos = d.cam_xmat[cam.id].reshape(3, 3), d.cam_xpos[cam.id]
        f = cell.config.height / 2 / math.tan(math.radians(m.cam_fovy[cam.id]) / 2)
        for b, geom in enumerate(wh.BLOB_GEOMS):
            p = R.T @ (d.geom_xpos[m.geom(geom).id] - pos)  # camera frame, looking along −z
            u = cell.config.width / 2 - 0.5 + f * p[0] / -p[2]
            v = cell.config.height / 2 - 0.5 - f * p[1] / -p[2]
            assert np.hypot(*(points[c, b] - (u, v))) < 0.6  # perspective + rasterisation


# ---------------------------------------------------------------- range finders


def expected_ranges(cell, T):
    """Closed form: rays along the tcp z axis from each site onto the face plane."""
    standoff = cell.config.standoff_mm * 1e-3
    rel = wh.invert(cell.reference) @ T  # pose in the reference frame; face: z = standoff
    out = []
    for site in wh.RANGE_SITES:
        local = cell.model.site(site).pos - cell.model.site("tcp").pos
        origin = rel[:3, :3] @ local + rel[:3, 3]
        direction = rel[:3, 2]
        out.append((standoff - origin[2]) / direction[2] * 1e3)
    return np.array(out)


@pytest.mark.parametrize(
    "motion",
    [
        (0, 0, 0, 0, 0, 0),
        (0, 0, 0, 0, 0, 6e-3),
        (0, 0, 0, 2e-3, -3e-3, -8e-3),
        (0.06, 0, 0, 0, 0, 0),
        (0, -0.05, 0.03, 1e-3, 0, 2e-3),
    ],
)
def test_ranges_at_known_distances(cell, motion):
    T = cell.place(cell.reference @ wh.motion_to_transform(motion))
    reading = cell.read(noise=False)
    assert reading.ok
    assert np.allclose(reading.ranges_mm, expected_ranges(cell, T), atol=1e-6)


def test_no_hit_beyond_the_active_range(cell):
    cell.place(cell.reference @ translation(z=-0.02))  # 35 mm from the face
    reading = cell.read(noise=False)
    assert np.isnan(reading.ranges_mm).all()
    assert len(reading.faults) == 4 and "no hit within 30.0 mm" in reading.faults[0]
    with pytest.raises(SensorFault, match="range finder 1"):
        cell.sense()


# ---------------------------------------------------------------- noise and faults


def test_noise_model(cell):
    images = cell.images()
    clean = cell.read(noise=False, images=images).vector
    noisy = np.array([cell.read(noise=True, images=images).vector for _ in range(400)])
    jitter = noisy[:, wh.IMAGE] - clean[wh.IMAGE]
    assert abs(jitter.std() - 0.23) < 0.02
    assert abs(jitter.mean()) < 0.02
    quantum = cell.config.noise.range_quantum_mm
    steps = noisy[:, wh.RANGE] / quantum
    assert np.allclose(steps, np.round(steps), atol=1e-9)
    assert 0.01 < (noisy[:, wh.RANGE] - clean[wh.RANGE]).std() < 0.04


def test_noise_is_seeded():
    a, b = wh.WHCell(seed=7), wh.WHCell(seed=7)
    try:
        assert np.array_equal(a.sense(), b.sense())
    finally:
        a.close()
        b.close()


def test_lost_blob_is_detected(cell):
    cell.hide_blob(0)
    with pytest.raises(SensorFault, match="cam_left: 1 blob.s. lost"):
        cell.sense()
    unguarded = cell.sense(guard=False, noise=False)
    assert np.allclose(unguarded[0:2], unguarded[2:4])  # a naive tracker repeats the other blob
    cell.hide_blob(0, False)
    assert cell.read().ok


def test_dead_range_finder_is_detected(cell):
    cell.kill_range_finder(2)
    with pytest.raises(SensorFault, match="range finder 3: no hit"):
        cell.sense()
    assert cell.sense(guard=False, noise=False)[wh.RANGE][2] == cell.config.range_max_mm
    with pytest.raises(ValueError, match="0-3"):
        cell.kill_range_finder(4)
    with pytest.raises(ValueError, match="0 or 1"):
        cell.hide_blob(2)
