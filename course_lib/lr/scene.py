"""The cell's MuJoCo model: ``sims/jaco_scene.xml`` plus dm-control's Kinova Jaco arm and hand,
composed with :class:`mujoco.MjSpec` (LR §III).

Adds the joint servos that stand in for the Jaco's own controller, gravity compensation, the
bowl drawn as one mesh, and the hand camera on the hand's side, skewed from the approach
direction by ``JacoConfig.hand_camera_skew`` (LR: more than 15°).
"""

from __future__ import annotations

import mujoco
import numpy as np

from course_lib.lr.config import ARM_LINK_GROUP, HIDDEN_GROUP, N_ARM, SCENE, JacoConfig, kinova_dir


def _quat_from_axes(x: np.ndarray, y: np.ndarray, z: np.ndarray) -> np.ndarray:
    quat = np.empty(4)
    mujoco.mju_mat2Quat(quat, np.column_stack([x, y, z]).ravel())
    return quat


# Servo settings (ours): the real Jaco runs its own joint controller; these stand in for it.
_ARM_KP = np.array([400.0, 400.0, 400.0, 150.0, 150.0, 150.0])  # N·m/rad
_ARM_KV = np.array([40.0, 40.0, 40.0, 10.0, 10.0, 10.0])  # N·m·s/rad (velocity feed-forward)
_ARM_TORQUE = np.array([40.0, 40.0, 40.0, 15.0, 15.0, 15.0])  # N·m limits
_ARM_ARMATURE = np.array([0.5, 0.5, 0.5, 0.2, 0.2, 0.2])  # kg·m², below dm-control's 4 / 2
_FINGER_KP = 10.0  # N·m/rad


def _add_bowl_visual(scene: mujoco.MjSpec, segments: int = 48) -> None:
    """Draw the bowl as one mesh (one draw call instead of 49) of the shape of its collision
    geoms, which move to a hidden group: the bottom disc, the wall and the rolled lip."""
    bowl = scene.body("bowl")
    disc, wall, lip = (bowl.geoms[i] for i in range(3))  # bowl_bottom, bowl_wall00, bowl_lip00
    r_in, r_out = wall.pos[0] - wall.size[0], wall.pos[0] + wall.size[0]
    z_low, z_top = wall.pos[2] - wall.size[2], lip.pos[2] + lip.size[0]
    z_floor, z_bottom = disc.pos[2] + disc.size[1], disc.pos[2] - disc.size[1]
    # cross-section from the inner floor's centre round to the outer bottom's centre
    profile = [
        (r_in, z_floor),
        (r_in, z_top),
        (r_out, z_top),
        (r_out, z_low),
        (disc.size[0], z_bottom),
    ]
    angles = np.linspace(0, 2 * np.pi, segments, endpoint=False)
    verts = [(0.0, 0.0, z_floor), (0.0, 0.0, z_bottom)]
    for r, z in profile:
        verts += [(r * np.cos(a), r * np.sin(a), z) for a in angles]
    faces = []
    for k in range(segments):
        n = (k + 1) % segments
        faces.append((0, 2 + k, 2 + n))  # inner floor (faces up)
        for ring in range(len(profile) - 1):
            a, b = 2 + ring * segments, 2 + (ring + 1) * segments
            faces += [(a + k, b + k, b + n), (a + k, b + n, a + n)]
        last = 2 + (len(profile) - 1) * segments
        faces.append((1, last + n, last + k))  # outer bottom (faces down)
    mesh = scene.add_mesh(name="bowl_visual")
    mesh.uservert = np.asarray(verts).ravel()
    mesh.userface = np.asarray(faces).ravel()
    for geom in bowl.geoms:
        geom.group = HIDDEN_GROUP
    bowl.add_geom(
        name="bowl_visual",
        type=mujoco.mjtGeom.mjGEOM_MESH,
        meshname="bowl_visual",
        material="bowl",
        contype=0,
        conaffinity=0,
        mass=0.0,
    )


def build_model(config: JacoConfig) -> mujoco.MjModel:
    """Compose the scene, dm-control's Jaco arm and hand, the servos and the hand camera."""
    scene = mujoco.MjSpec.from_file(str(SCENE))
    kinova = kinova_dir()
    arm = mujoco.MjSpec.from_file(str(kinova / "jaco_arm.xml"))
    hand = mujoco.MjSpec.from_file(str(kinova / "jaco_hand.xml"))
    arm.site("wristsite").attach_body(hand.body("hand"), "hand/", "")
    scene.site("arm_mount").attach_body(arm.body("b_base"), "arm/", "")

    for i in range(N_ARM):
        joint = scene.joint(f"arm/joint_{i + 1}")
        joint.armature, joint.frictionloss = _ARM_ARMATURE[i], 0.0
        servo = scene.add_actuator(name=f"servo_{i + 1}", target=joint.name)
        servo.trntype = mujoco.mjtTrn.mjTRN_JOINT
        servo.set_to_intvelocity(kp=_ARM_KP[i])
        servo.actrange = [-100.0, 100.0]
        servo.forcelimited, servo.forcerange = True, [-_ARM_TORQUE[i], _ARM_TORQUE[i]]
    for i in range(N_ARM):
        ff = scene.add_actuator(name=f"feedforward_{i + 1}", target=f"arm/joint_{i + 1}")
        ff.trntype = mujoco.mjtTrn.mjTRN_JOINT
        ff.set_to_velocity(kv=_ARM_KV[i])
        ff.forcelimited, ff.forcerange = True, [-_ARM_TORQUE[i], _ARM_TORQUE[i]]
    for i in range(3):
        finger = scene.add_actuator(name=f"finger_{i + 1}", target=f"arm/hand/finger_{i + 1}")
        finger.trntype = mujoco.mjtTrn.mjTRN_JOINT
        finger.set_to_position(kp=_FINGER_KP)
        finger.forcelimited = True
        finger.forcerange = [-config.finger_torque, config.finger_torque]

    for body in scene.bodies:  # the Jaco's controller compensates gravity
        if body.name.startswith("arm/"):
            body.gravcomp = 1.0
        if body.name.startswith("arm/b_"):  # links the hand camera cannot see (not drawn there)
            for geom in body.geoms:
                geom.group = ARM_LINK_GROUP
    _add_bowl_visual(scene)

    # Hand camera (LR §III): on the hand's side, above the fingers, tilted by the skew angle.
    grip = scene.site("arm/hand/gripsite")
    hand_body = scene.body("arm/hand/hand")
    cam = hand_body.add_camera(name="hand", fovy=config.hand_camera_fovy)
    # gripsite frame in the hand body: x the finger-closing axis, z the approach direction
    rot = np.empty(9)
    mujoco.mju_quat2Mat(rot, grip.quat)
    g = rot.reshape(3, 3)
    gy, gz = g[:, 1], g[:, 2]
    cam.pos = np.asarray(grip.pos) - 0.085 * gz + 0.055 * gy
    skew = np.deg2rad(config.hand_camera_skew)
    view = np.cos(skew) * gz - np.sin(skew) * gy  # tilted towards the approach axis
    right = np.cross(view, gy)
    right /= np.linalg.norm(right)
    cam.quat = _quat_from_axes(right, np.cross(right, view), -view)
    return scene.compile()
