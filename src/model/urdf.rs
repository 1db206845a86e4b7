//! URDF to [`Model`]: parse with `urdf-rs`, check that the moving joints form one serial chain,
//! merge links on fixed joints into their parent body, keep every link as a named frame.

use super::{
    Frame, Joint, JointKind, JointLimits, Model, ModelError, RigidInertia, STANDARD_GRAVITY,
};
use nalgebra::{IsometryMatrix3, Matrix3, Rotation3, Translation3, Vector3};
use std::collections::HashMap;
use std::path::Path;
use urdf_rs::JointType;

/// A validated chain with a run-time number of joints, before it becomes a `Model<N>`.
#[derive(Debug)]
struct Chain {
    name: String,
    joints: Vec<Joint>,
    bodies: Vec<RigidInertia>,
    frames: Vec<Frame>,
}

/// The number of moving joints of a URDF file, after the same checks as loading it, so that
/// a caller can pick the model size before building it.
///
/// # Errors
/// Any [`ModelError`] that loading the file would give.
pub fn count_dof(path: &Path) -> Result<usize, ModelError> {
    Ok(Chain::from_robot(&read(path)?)?.joints.len())
}

fn read(path: &Path) -> Result<urdf_rs::Robot, ModelError> {
    urdf_rs::read_file(path)
        .map_err(|e| ModelError::Urdf { path: path.to_owned(), message: e.to_string() })
}

fn pose(p: &urdf_rs::Pose) -> IsometryMatrix3<f64> {
    let [x, y, z] = p.xyz.0;
    let [roll, pitch, yaw] = p.rpy.0;
    // URDF rpy: fixed axes x, then y, then z: R = Rz(yaw) Ry(pitch) Rx(roll).
    IsometryMatrix3::from_parts(
        Translation3::new(x, y, z),
        Rotation3::from_euler_angles(roll, pitch, yaw),
    )
}

fn link_inertia(link: &urdf_rs::Link) -> Result<RigidInertia, ModelError> {
    let i = &link.inertial.inertia;
    let tensor = Matrix3::new(i.ixx, i.ixy, i.ixz, i.ixy, i.iyy, i.iyz, i.ixz, i.iyz, i.izz);
    let local =
        RigidInertia { mass: link.inertial.mass.value, com: Vector3::zeros(), inertia: tensor };
    local.validate(&link.name)?;
    Ok(local.transformed(&pose(&link.inertial.origin)))
}

fn is_moving(kind: &JointType) -> bool {
    matches!(kind, JointType::Revolute | JointType::Continuous | JointType::Prismatic)
}

impl Chain {
    fn from_robot(robot: &urdf_rs::Robot) -> Result<Self, ModelError> {
        let link_index: HashMap<&str, usize> =
            robot.links.iter().enumerate().map(|(i, l)| (l.name.as_str(), i)).collect();
        let mut parent_joint: Vec<Option<usize>> = vec![None; robot.links.len()];
        let mut children: Vec<Vec<usize>> = vec![Vec::new(); robot.links.len()];
        for (j, joint) in robot.joints.iter().enumerate() {
            let kind = &joint.joint_type;
            if !is_moving(kind) && *kind != JointType::Fixed {
                return Err(ModelError::UnsupportedJoint {
                    joint: joint.name.clone(),
                    kind: format!("{kind:?}").to_lowercase(),
                });
            }
            if let Some(m) = &joint.mimic {
                return Err(ModelError::Mimic {
                    joint: joint.name.clone(),
                    mimicked: m.joint.clone(),
                });
            }
            let find = |name: &str| {
                link_index.get(name).copied().ok_or_else(|| ModelError::UnknownLink {
                    joint: joint.name.clone(),
                    link: name.to_owned(),
                })
            };
            let (parent, child) = (find(&joint.parent.link)?, find(&joint.child.link)?);
            if let Some(first) = parent_joint[child] {
                return Err(ModelError::TwoParents {
                    link: robot.links[child].name.clone(),
                    first: robot.joints[first].name.clone(),
                    second: joint.name.clone(),
                });
            }
            parent_joint[child] = Some(j);
            children[parent].push(j);
        }
        let roots: Vec<usize> =
            (0..robot.links.len()).filter(|&l| parent_joint[l].is_none()).collect();
        if roots.len() != 1 {
            return Err(ModelError::Roots {
                count: roots.len(),
                links: roots
                    .iter()
                    .map(|&l| robot.links[l].name.as_str())
                    .collect::<Vec<_>>()
                    .join(", "),
            });
        }

        // First moving joint in each link's subtree (None: only fixed joints below), with the
        // branch check on the way. One root and one parent per link make this a tree, so the
        // recursion ends.
        fn first_mover(
            robot: &urdf_rs::Robot,
            children: &[Vec<usize>],
            link_index: &HashMap<&str, usize>,
            link: usize,
        ) -> Result<Option<usize>, ModelError> {
            let mut found: Option<usize> = None;
            for &j in &children[link] {
                let joint = &robot.joints[j];
                let below = first_mover(
                    robot,
                    children,
                    link_index,
                    link_index[joint.child.link.as_str()],
                )?;
                let here = if is_moving(&joint.joint_type) { Some(j) } else { below };
                if let (Some(a), Some(b)) = (found, here) {
                    return Err(ModelError::Tree {
                        link: robot.links[link].name.clone(),
                        first: robot.joints[a].name.clone(),
                        second: robot.joints[b].name.clone(),
                    });
                }
                found = found.or(here);
            }
            Ok(found)
        }
        first_mover(robot, &children, &link_index, roots[0])?;

        let mut chain = Chain {
            name: robot.name.clone(),
            joints: Vec::new(),
            bodies: Vec::new(),
            frames: Vec::new(),
        };
        // Depth-first walk; moving joints come in chain order because at most one branch of
        // every link holds any.
        let mut stack = vec![(roots[0], None::<usize>, IsometryMatrix3::identity())];
        while let Some((link, body, placement)) = stack.pop() {
            let urdf_link = &robot.links[link];
            chain.frames.push(Frame { name: urdf_link.name.clone(), body, placement });
            let inertia = link_inertia(urdf_link)?;
            if let Some(b) = body {
                chain.bodies[b] = chain.bodies[b].combined(&inertia.transformed(&placement));
            }
            for &j in &children[link] {
                let joint = &robot.joints[j];
                let child = link_index[joint.child.link.as_str()];
                let origin = placement * pose(&joint.origin);
                if is_moving(&joint.joint_type) {
                    chain.joints.push(moving_joint(joint, origin)?);
                    chain.bodies.push(RigidInertia::zero());
                    stack.push((child, Some(chain.joints.len() - 1), IsometryMatrix3::identity()));
                } else {
                    stack.push((child, body, origin));
                }
            }
        }
        // Every moving body needs mass or inertia; name the link that carries the body frame.
        for (k, body) in chain.bodies.iter().enumerate() {
            if body.mass == 0.0 && body.inertia.iter().all(|x| *x == 0.0) {
                let link = chain.frames.iter().find(|f| f.body == Some(k)).map(|f| f.name.clone());
                return Err(ModelError::MissingInertial {
                    link: link.unwrap_or_default(),
                    joint: chain.joints[k].name.clone(),
                });
            }
        }
        Ok(chain)
    }
}

fn moving_joint(joint: &urdf_rs::Joint, origin: IsometryMatrix3<f64>) -> Result<Joint, ModelError> {
    let [x, y, z] = joint.axis.xyz.0;
    let axis = Vector3::new(x, y, z);
    let norm = axis.norm();
    if !norm.is_finite() || norm < 1e-9 {
        return Err(ModelError::BadAxis { joint: joint.name.clone(), x, y, z });
    }
    let l = &joint.limit;
    let (kind, lower, upper) = match joint.joint_type {
        JointType::Prismatic => (JointKind::Prismatic, l.lower, l.upper),
        JointType::Continuous => (JointKind::Revolute, f64::NEG_INFINITY, f64::INFINITY),
        _ => (JointKind::Revolute, l.lower, l.upper),
    };
    let limits = JointLimits { lower, upper, velocity: l.velocity, effort: l.effort };
    let usable = |v: f64| v.is_finite() && v > 0.0;
    if lower.is_nan()
        || upper.is_nan()
        || lower >= upper
        || !usable(l.velocity)
        || !usable(l.effort)
    {
        return Err(ModelError::BadLimits {
            joint: joint.name.clone(),
            lower,
            upper,
            velocity: l.velocity,
            effort: l.effort,
        });
    }
    Ok(Joint { name: joint.name.clone(), kind, origin, axis: axis / norm, limits })
}

impl<const N: usize> Model<N> {
    /// Loads a URDF file: gravity `(0, 0, −9.81)` m/s², no armature, no payload.
    ///
    /// # Errors
    /// [`ModelError`] naming the joint, link or file at fault: unreadable file, a tree of
    /// moving joints, mimic/floating/planar joints, a moving body without inertial, bad
    /// limits, or a number of moving joints other than `N`.
    pub fn from_urdf_file(path: &Path) -> Result<Self, ModelError> {
        Self::from_robot(&read(path)?)
    }

    /// Loads a URDF from a string (see [`Model::from_urdf_file`]).
    ///
    /// # Errors
    /// As [`Model::from_urdf_file`].
    pub fn from_urdf_str(xml: &str) -> Result<Self, ModelError> {
        let robot = urdf_rs::read_from_string(xml)
            .map_err(|e| ModelError::Urdf { path: "<string>".into(), message: e.to_string() })?;
        Self::from_robot(&robot)
    }

    fn from_robot(robot: &urdf_rs::Robot) -> Result<Self, ModelError> {
        let chain = Chain::from_robot(robot)?;
        let found = chain.joints.len();
        let mismatch = || ModelError::DofMismatch { expected: N, found };
        let joints: [Joint; N] = chain.joints.try_into().map_err(|_| mismatch())?;
        let bodies: [RigidInertia; N] = chain.bodies.try_into().map_err(|_| mismatch())?;
        let mut model = Self {
            name: chain.name,
            joints,
            urdf_bodies: bodies,
            bodies,
            frames: chain.frames,
            gravity: Vector3::new(0.0, 0.0, -STANDARD_GRAVITY),
            armature: [0.0; N],
            payload: None,
            planar: false,
        };
        model.planar = model.lies_in_plane();
        Ok(model)
    }
}
