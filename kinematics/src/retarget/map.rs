//! The retarget map: which of a robot's points stand for the conductor's shoulders, elbows and
//! wrists, which joints move each arm, and which turn the head; found from the description
//! ([`RetargetMap::find`], with the reasons for each choice) or read from TOML beside it.
//!
//! Finding an arm: its shoulder is the joint nearest the root whose name (or its body's) says
//! the side (`right`, `r`, `left`, `l`, also in camel case) and the shoulder (`shoulder`, `sho`);
//! its elbow the first joint below that says `elbow`/`el` (else the first joint 2 cm or more from
//! the shoulder); its wrist the first site or body below the elbow that says `wrist`/`hand`/`palm`
//! (else the end of the forearm, estimated as twice its centre of mass from the elbow, as for a
//! uniform rod). The shoulder's centre is the point nearest to the axes of the joints between
//! the shoulder and the elbow, fixed in the body the arm hangs from. The arm's joints are those
//! from the shoulder to the wrist point; the waist and the hand's own joints are not moved.

use std::fmt::Write as _;

use nalgebra::{Isometry3, Matrix3, Point3, Vector3};
use serde::{Deserialize, Serialize};

use super::lifting::Side;
use crate::model::RobotModel;

/// What to do when an arm cannot be found.
const WRITE_A_MAP: &str =
    "write its map by hand (README: Bring your own robot) and give it with --map";

/// A point of the robot: a site, or the origin of a body, moved by `offset_m` in its frame.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PointRef {
    /// A site's or a body's name.
    pub at: String,
    /// Offset in the site's body frame, m.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub offset_m: [f64; 3],
}

/// `p` to the nanometre: a map file shows the description's numbers, not rounding noise.
fn rounded(p: &Point3<f64>) -> [f64; 3] {
    p.coords.map(|v| (v * 1e9).round() / 1e9).into()
}

fn is_zero(v: &[f64; 3]) -> bool {
    v.iter().all(|x| *x == 0.0)
}

/// One arm.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ArmMap {
    /// The shoulder's centre (it must not move with the arm's joints).
    pub shoulder: PointRef,
    /// The elbow.
    pub elbow: PointRef,
    /// The wrist.
    pub wrist: PointRef,
    /// The joints the retargeting moves for this arm, shoulder first.
    pub joints: Vec<String>,
}

/// The head's joints, where it has them.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HeadMap {
    /// Turns the head left (positive) and right.
    pub pan: Option<String>,
    /// Tilts it down (positive) and up.
    pub tilt: Option<String>,
}

/// Which points and joints of a robot the retargeting uses.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RetargetMap {
    /// The robot's right arm (driven by the conductor's right arm).
    pub right: ArmMap,
    /// The robot's left arm.
    pub left: ArmMap,
    /// The head.
    #[serde(default)]
    pub head: HeadMap,
}

/// A robot that cannot be retargeted to, or a map that does not fit it.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum RetargetError {
    /// An arm could not be found.
    #[error("robot {robot:?} has no {side} arm that conductor can find: {why}")]
    NoArm {
        /// The robot.
        robot: String,
        /// `right` or `left`.
        side: &'static str,
        /// What was looked for and not found.
        why: String,
    },
    /// A map names a point the robot does not have.
    #[error("{what}: robot {robot:?} has no site or body {name:?}")]
    UnknownPoint {
        /// The map entry.
        what: String,
        /// The robot.
        robot: String,
        /// The name given.
        name: String,
    },
    /// A map names a joint the robot does not have.
    #[error("{what}: robot {robot:?} has no joint {name:?}")]
    UnknownJoint {
        /// The map entry.
        what: String,
        /// The robot.
        robot: String,
        /// The name given.
        name: String,
    },
    /// A map's arm joint cannot move its wrist.
    #[error("{side} arm: joint {joint:?} is not on the way from the world to the wrist {wrist:?}")]
    JointOffChain {
        /// `right` or `left`.
        side: &'static str,
        /// The joint.
        joint: String,
        /// The wrist point.
        wrist: String,
    },
    /// A map file is not valid TOML of the map's form.
    #[error("not a retarget map: {0}")]
    Toml(String),
}

/// A map found from a description, and why each part was chosen.
#[derive(Clone, Debug, PartialEq)]
pub struct FoundMap {
    /// The map.
    pub map: RetargetMap,
    /// One line per choice.
    pub reasons: Vec<String>,
}

/// A map resolved in its robot: both arms (right, left) and the head's (pan, tilt) joints.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Resolved {
    pub(crate) arms: [ResolvedArm; 2],
    pub(crate) head: (Option<usize>, Option<usize>),
}

/// One arm, resolved to body indices and joint indices.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct ResolvedArm {
    pub(crate) shoulder: (usize, Point3<f64>),
    pub(crate) elbow: (usize, Point3<f64>),
    pub(crate) wrist: (usize, Point3<f64>),
    pub(crate) joints: Vec<usize>,
}

#[derive(Clone, Copy, PartialEq, Eq)]
enum Role {
    Shoulder,
    Elbow,
    Wrist,
}

/// A name's words, lower case: split at anything not a letter or digit and at camel humps.
fn words(name: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut word = String::new();
    let mut previous_lower = false;
    for c in name.chars() {
        if !c.is_alphanumeric() {
            if !word.is_empty() {
                out.push(std::mem::take(&mut word));
            }
            previous_lower = false;
            continue;
        }
        if c.is_uppercase() && previous_lower && !word.is_empty() {
            out.push(std::mem::take(&mut word));
        }
        // "RShoulder", "LElbow": a lone capital before a capitalised word is a word of its own.
        if c.is_lowercase() && word.len() > 1 && word.chars().all(char::is_uppercase) {
            let last = word.pop().unwrap_or(c);
            out.push(std::mem::take(&mut word));
            word.push(last);
        }
        previous_lower = c.is_lowercase() || c.is_ascii_digit();
        word.push(c);
    }
    if !word.is_empty() {
        out.push(word);
    }
    out.into_iter().map(|w| w.to_lowercase()).collect()
}

fn side_of(words: &[String]) -> Option<Side> {
    let right = words
        .iter()
        .any(|w| matches!(w.as_str(), "right" | "r" | "rt"));
    let left = words
        .iter()
        .any(|w| matches!(w.as_str(), "left" | "l" | "lt"));
    match (right, left) {
        (true, false) => Some(Side::Right),
        (false, true) => Some(Side::Left),
        _ => None,
    }
}

fn has_role(words: &[String], role: Role) -> bool {
    words.iter().any(|w| match role {
        Role::Shoulder => w.starts_with("shoulder") || w == "sho" || w == "shldr",
        Role::Elbow => w.starts_with("elbow") || w == "el" || w == "elb",
        Role::Wrist => w.starts_with("wrist") || w.starts_with("hand") || w == "palm",
    })
}

fn says(name: &str, side: Side, role: Role) -> bool {
    let w = words(name);
    side_of(&w) == Some(side) && has_role(&w, role)
}

/// Whether body `b` is `ancestor` or below it.
fn is_below(model: &RobotModel, mut b: usize, ancestor: usize) -> bool {
    loop {
        if b == ancestor {
            return true;
        }
        match model.bodies[b].parent {
            Some(p) => b = p,
            None => return false,
        }
    }
}

fn depth(model: &RobotModel, mut b: usize) -> usize {
    let mut d = 0;
    while let Some(p) = model.bodies[b].parent {
        d += 1;
        b = p;
    }
    d
}

fn fmt_point(p: &Point3<f64>) -> String {
    format!("({:.4}, {:.4}, {:.4}) m", p.x, p.y, p.z)
}

/// The point nearest to the lines (point, unit direction) in the least-squares sense, if they
/// are not all parallel.
fn nearest_to_lines(lines: &[(Point3<f64>, Vector3<f64>)]) -> Option<Point3<f64>> {
    let mut a = Matrix3::zeros();
    let mut b = Vector3::zeros();
    for (p, d) in lines {
        let projector = Matrix3::identity() - d * d.transpose();
        a += projector;
        b += projector * p.coords;
    }
    let smallest = a.symmetric_eigenvalues().min();
    (lines.len() >= 2 && smallest > 1e-6).then(|| a.lu().solve(&b).map(Point3::from))?
}

struct Finder<'m> {
    model: &'m RobotModel,
    poses: Vec<Isometry3<f64>>,
}

impl Finder<'_> {
    fn no_arm(&self, side: Side, why: impl Into<String>) -> RetargetError {
        RetargetError::NoArm {
            robot: self.model.name.clone(),
            side: side.name(),
            why: why.into(),
        }
    }

    /// A hinge's axis line in the world at rest.
    fn axis_line(&self, h: usize) -> (Point3<f64>, Vector3<f64>) {
        let hinge = &self.model.hinges[h];
        let frame = &self.poses[hinge.body];
        (
            frame * hinge.anchor_m,
            frame.rotation * hinge.axis.into_inner(),
        )
    }

    fn arm(&self, side: Side, reasons: &mut Vec<String>) -> Result<ArmMap, RetargetError> {
        let model = self.model;
        let s = side.name();
        let hinge_says = |h: usize, role| {
            says(&model.hinges[h].name, side, role)
                || says(&model.bodies[model.hinges[h].body].name, side, role)
        };
        let shoulder = (0..model.dof())
            .filter(|&h| hinge_says(h, Role::Shoulder))
            .min_by_key(|&h| depth(model, model.hinges[h].body))
            .ok_or_else(|| {
                self.no_arm(
                    side,
                    format!(
                        "no joint or body is named for the {s} shoulder (a name with \
                         right/r/left/l and shoulder/sho); {WRITE_A_MAP}"
                    ),
                )
            })?;
        let shoulder_body = model.hinges[shoulder].body;
        let below_shoulder =
            |h: usize| h != shoulder && is_below(model, model.hinges[h].body, shoulder_body);
        let (shoulder_anchor, _) = self.axis_line(shoulder);
        let elbow_reason;
        let elbow = match (0..model.dof())
            .filter(|&h| below_shoulder(h) && hinge_says(h, Role::Elbow))
            .min_by_key(|&h| depth(model, model.hinges[h].body))
        {
            Some(h) => {
                elbow_reason = format!("{s} elbow: joint {} (its name)", model.hinges[h].name);
                h
            }
            None => {
                let h = (0..model.dof())
                    .filter(|&h| below_shoulder(h))
                    .filter(|&h| (self.axis_line(h).0 - shoulder_anchor).norm() >= 0.02)
                    .min_by_key(|&h| depth(model, model.hinges[h].body))
                    .ok_or_else(|| {
                        self.no_arm(
                            side,
                            format!(
                                "below the shoulder joint {} there is no elbow (no joint named \
                                 elbow/el, nor any joint 2 cm or more from the shoulder)",
                                model.hinges[shoulder].name
                            ),
                        )
                    })?;
                elbow_reason = format!(
                    "{s} elbow: joint {} (no joint below the shoulder is named for the elbow: the \
                     first one 2 cm or more from it)",
                    model.hinges[h].name
                );
                h
            }
        };
        let elbow_body = model.hinges[elbow].body;
        // The shoulder's centre: nearest to the axes of the joints from the shoulder down to
        // (not including) the elbow, fixed in the body the arm hangs from.
        let upper: Vec<usize> = model
            .chain_to(elbow_body)
            .into_iter()
            .filter(|&h| h != elbow && (h == shoulder || below_shoulder(h)))
            .collect();
        let lines: Vec<_> = upper.iter().map(|&h| self.axis_line(h)).collect();
        let centre = nearest_to_lines(&lines).unwrap_or(shoulder_anchor);
        let mount = model.bodies[shoulder_body].parent.unwrap_or(0);
        let offset = self.poses[mount].inverse() * centre;
        let names = |hs: &[usize]| {
            hs.iter()
                .map(|&h| model.hinges[h].name.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        };
        reasons.push(format!(
            "{s} shoulder: joint {} (its name); centre {} where the axes of {} pass nearest, \
             fixed in {}",
            model.hinges[shoulder].name,
            fmt_point(&centre),
            names(&upper),
            model.bodies[mount].name
        ));
        reasons.push(elbow_reason);
        let wrist = self.wrist(side, elbow, reasons)?;
        let (wrist_body, wrist_point) = model
            .point(&wrist.at)
            .map(|(b, p)| (b, p + Vector3::from(wrist.offset_m)))
            .unwrap_or((elbow_body, Point3::origin()));
        // From the shoulder to the wrist point, without the hinge of the wrist's own body when
        // the point is on its axis (a wrist roll moves the hand, not the wrist).
        let mount_chain = model.chain_to(mount);
        let joints: Vec<usize> = model
            .chain_to(wrist_body)
            .into_iter()
            .filter(|h| !mount_chain.contains(h))
            .filter(|&h| {
                let hinge = &model.hinges[h];
                let on_axis = hinge.body == wrist_body && {
                    let d = wrist_point - hinge.anchor_m;
                    (d - hinge.axis.into_inner() * d.dot(&hinge.axis)).norm() < 1e-9
                };
                !on_axis
            })
            .collect();
        reasons.push(format!(
            "{s} arm: {} joints moved ({})",
            joints.len(),
            names(&joints)
        ));
        let world_y = centre.y;
        if (side == Side::Right) != (world_y < 0.0) {
            reasons.push(format!(
                "note: the {s} shoulder is at y = {world_y:.3} m; conductor expects x forward, \
                 y to the robot's left, z up"
            ));
        }
        Ok(ArmMap {
            shoulder: PointRef {
                at: model.bodies[mount].name.clone(),
                offset_m: rounded(&offset),
            },
            elbow: PointRef {
                at: model.bodies[elbow_body].name.clone(),
                offset_m: rounded(&model.hinges[elbow].anchor_m),
            },
            wrist,
            joints: joints
                .iter()
                .map(|&h| model.hinges[h].name.clone())
                .collect(),
        })
    }

    /// The first site or body below the elbow named for the wrist, or the forearm's far end.
    fn wrist(
        &self,
        side: Side,
        elbow: usize,
        reasons: &mut Vec<String>,
    ) -> Result<PointRef, RetargetError> {
        let model = self.model;
        let s = side.name();
        let elbow_body = model.hinges[elbow].body;
        let site = model
            .sites
            .iter()
            .filter(|site| {
                is_below(model, site.body, elbow_body) && says(&site.name, side, Role::Wrist)
            })
            .min_by_key(|site| depth(model, site.body));
        let body = (0..model.bodies.len())
            .filter(|&b| {
                is_below(model, b, elbow_body) && says(&model.bodies[b].name, side, Role::Wrist)
            })
            .min_by_key(|&b| depth(model, b));
        match (site, body) {
            (Some(site), b) if b.is_none_or(|b| depth(model, site.body) <= depth(model, b)) => {
                reasons.push(format!("{s} wrist: site {} (its name)", site.name));
                return Ok(PointRef {
                    at: site.name.clone(),
                    offset_m: [0.0; 3],
                });
            }
            (_, Some(b)) => {
                reasons.push(format!(
                    "{s} wrist: body {} (its name), at its origin",
                    model.bodies[b].name
                ));
                return Ok(PointRef {
                    at: model.bodies[b].name.clone(),
                    offset_m: [0.0; 3],
                });
            }
            _ => {}
        }
        // The end of the forearm: follow single children down from the elbow's body.
        let mut end = elbow_body;
        loop {
            let children: Vec<usize> = (0..model.bodies.len())
                .filter(|&b| model.bodies[b].parent == Some(end))
                .collect();
            match children.as_slice() {
                [only] => end = *only,
                _ => break,
            }
        }
        let Some(inertial) = model.bodies[end].inertial else {
            return Err(self.no_arm(
                side,
                format!(
                    "no site or body below the elbow is named for the wrist or hand, and {} has \
                     no inertia to tell where the forearm ends; {WRITE_A_MAP}",
                    model.bodies[end].name
                ),
            ));
        };
        let anchor = model.bodies[end]
            .hinge
            .map_or_else(Point3::origin, |h| model.hinges[h].anchor_m);
        let tip = anchor + (inertial.com_m - anchor) * 2.0;
        reasons.push(format!(
            "{s} wrist: no site or body below the elbow is named for the wrist or hand; the end \
             of {} estimated at twice its centre of mass from its joint (a uniform forearm): {} \
             in its frame",
            model.bodies[end].name,
            fmt_point(&tip)
        ));
        Ok(PointRef {
            at: model.bodies[end].name.clone(),
            offset_m: rounded(&tip),
        })
    }

    fn head(&self, reasons: &mut Vec<String>) -> HeadMap {
        let model = self.model;
        let find = |exact: &str, turns: &[&str]| {
            model.hinge_index(exact).or_else(|| {
                (0..model.dof()).find(|&h| {
                    let w = words(&model.hinges[h].name);
                    w.iter().any(|x| x == "head" || x == "neck")
                        && w.iter().any(|x| turns.contains(&x.as_str()))
                })
            })
        };
        let pan = find("head_pan", &["pan", "yaw"]);
        let tilt = find("head_tilt", &["tilt", "pitch"]);
        let name = |h: Option<usize>| h.map(|h| model.hinges[h].name.clone());
        reasons.push(match (pan, tilt) {
            (None, None) => "head: no joint named for a head's or neck's pan/yaw or tilt/pitch; the head is not moved".into(),
            _ => format!(
                "head: pan {}, tilt {}",
                name(pan).unwrap_or_else(|| "none".into()),
                name(tilt).unwrap_or_else(|| "none".into())
            ),
        });
        HeadMap {
            pan: name(pan),
            tilt: name(tilt),
        }
    }
}

impl RetargetMap {
    /// Finds the map of `model` from its names and its tree, with the reasons.
    pub fn find(model: &RobotModel) -> Result<FoundMap, RetargetError> {
        let mut poses = Vec::new();
        model.forward(&model.rest_pose_rad(), &mut poses);
        let finder = Finder { model, poses };
        let mut reasons = Vec::new();
        if let Some(base) = &model.floating_base {
            reasons.push(format!(
                "base: the free joint of {base} is welded where the description puts it"
            ));
        }
        let right = finder.arm(Side::Right, &mut reasons)?;
        let left = finder.arm(Side::Left, &mut reasons)?;
        let head = finder.head(&mut reasons);
        let map = Self { right, left, head };
        map.resolve(model)?;
        Ok(FoundMap { map, reasons })
    }

    /// The map in `text` (TOML).
    pub fn parse(text: &str) -> Result<Self, RetargetError> {
        toml::from_str(text).map_err(|e| RetargetError::Toml(e.to_string()))
    }

    /// The map as TOML, with a header comment.
    pub fn to_toml(&self, header: &str) -> String {
        let body = toml::to_string(self).unwrap_or_default();
        let mut out = String::new();
        for line in header.lines() {
            let _ = writeln!(out, "# {line}");
        }
        out + &body
    }

    /// The arm of `side`.
    pub fn arm(&self, side: Side) -> &ArmMap {
        match side {
            Side::Right => &self.right,
            Side::Left => &self.left,
        }
    }

    /// Checks the map against `model`: every name exists, the shoulders do not move with their
    /// arm's joints, and every arm joint is on the way to its wrist.
    pub fn check(&self, model: &RobotModel) -> Result<(), RetargetError> {
        self.resolve(model).map(|_| ())
    }

    /// The joints the map moves in `model`, by index: both arms' (right first), then the head's.
    pub fn joint_indices(
        &self,
        model: &RobotModel,
    ) -> Result<(Vec<usize>, Vec<usize>), RetargetError> {
        let resolved = self.resolve(model)?;
        let arms = resolved
            .arms
            .iter()
            .flat_map(|a| a.joints.iter().copied())
            .collect();
        let (pan, tilt) = resolved.head;
        Ok((arms, pan.into_iter().chain(tilt).collect()))
    }

    /// The smallest number of joints of either arm.
    pub fn fewest_arm_joints(&self) -> usize {
        self.right.joints.len().min(self.left.joints.len())
    }

    /// The map's points and joints in `model`, checked: every name exists, the shoulder does
    /// not move with the arm's joints, and every arm joint is on the way to its wrist.
    pub(crate) fn resolve(&self, model: &RobotModel) -> Result<Resolved, RetargetError> {
        let point = |what: String, p: &PointRef| {
            model
                .point(&p.at)
                .map(|(b, at)| (b, at + Vector3::from(p.offset_m)))
                .ok_or(RetargetError::UnknownPoint {
                    what,
                    robot: model.name.clone(),
                    name: p.at.clone(),
                })
        };
        let joint = |what: String, name: &str| {
            model.hinge_index(name).ok_or(RetargetError::UnknownJoint {
                what,
                robot: model.name.clone(),
                name: name.to_string(),
            })
        };
        let arm = |side: Side| -> Result<ResolvedArm, RetargetError> {
            let s = side.name();
            let arm = self.arm(side);
            let wrist = point(format!("{s}.wrist"), &arm.wrist)?;
            let chain = model.chain_to(wrist.0);
            let mut joints = Vec::new();
            for name in &arm.joints {
                let h = joint(format!("{s}.joints"), name)?;
                if !chain.contains(&h) {
                    return Err(RetargetError::JointOffChain {
                        side: s,
                        joint: name.clone(),
                        wrist: arm.wrist.at.clone(),
                    });
                }
                joints.push(h);
            }
            let shoulder = point(format!("{s}.shoulder"), &arm.shoulder)?;
            if let Some(h) = model
                .chain_to(shoulder.0)
                .iter()
                .find(|h| joints.contains(h))
            {
                return Err(RetargetError::JointOffChain {
                    side: s,
                    joint: format!(
                        "{} (it moves the shoulder {:?}, which must stay fixed)",
                        model.hinges[*h].name, arm.shoulder.at
                    ),
                    wrist: arm.wrist.at.clone(),
                });
            }
            Ok(ResolvedArm {
                shoulder,
                elbow: point(format!("{s}.elbow"), &arm.elbow)?,
                wrist,
                joints,
            })
        };
        let head_joint = |what: &str, name: &Option<String>| {
            name.as_deref().map(|n| joint(what.into(), n)).transpose()
        };
        Ok(Resolved {
            arms: [arm(Side::Right)?, arm(Side::Left)?],
            head: (
                head_joint("head.pan", &self.head.pan)?,
                head_joint("head.tilt", &self.head.tilt)?,
            ),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_split_into_words_in_every_convention() {
        assert_eq!(
            words("left_shoulder_pitch_joint"),
            ["left", "shoulder", "pitch", "joint"]
        );
        assert_eq!(words("r_sho_pitch"), ["r", "sho", "pitch"]);
        assert_eq!(words("RShoulderPitch"), ["r", "shoulder", "pitch"]);
        assert_eq!(words("LElbowYaw"), ["l", "elbow", "yaw"]);
        assert_eq!(words("rightHand2"), ["right", "hand2"]);
        assert!(says("l_el", Side::Left, Role::Elbow));
        assert!(!says("l_el", Side::Right, Role::Elbow));
        assert!(says("RShoulderRoll", Side::Right, Role::Shoulder));
        assert!(!says("l_hip_roll", Side::Left, Role::Shoulder));
        assert!(says("left_wrist_roll_link", Side::Left, Role::Wrist));
    }

    #[test]
    fn axes_meet_at_the_shoulder_centre() {
        let centre = Point3::new(0.1, -0.2, 0.3);
        let lines = [
            (centre + Vector3::new(0.0, 0.05, 0.0), Vector3::y()),
            (centre + Vector3::new(0.3, 0.0, 0.0), Vector3::x()),
        ];
        let found = nearest_to_lines(&lines).expect("not parallel");
        assert!((found - centre).norm() < 1e-12);
        assert!(nearest_to_lines(&lines[..1]).is_none());
        assert!(nearest_to_lines(&[lines[0], (Point3::origin(), Vector3::y())]).is_none());
    }
}
