//! The push at `full` fidelity: a compliant, unilateral, frictionless contact between a robot's
//! front and a face of the object (SPEC 5). The robot's front is the centre of its pushing
//! surface, `push_offset_m` ahead of its trunk centre; it presses on a face when it is past the
//! face's plane (penetration along the face's inward normal) and within the face's extent. The
//! force is a spring and damper on the penetration, never pulling.

/// Stiffness and damping of the robot-object contact.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FaceContactSettings {
    /// Spring (N/m).
    pub stiffness_n_per_m: f64,
    /// Damper (N s/m).
    pub damping_ns_per_m: f64,
    /// How far past the face's ends the robot's front still touches it (m): the pushing
    /// surface's own half width.
    pub margin_m: f64,
}

impl Default for FaceContactSettings {
    /// 5 kN/m (a 40 N push sinks 8 mm: a padded bumper), 150 N s/m.
    fn default() -> Self {
        Self {
            stiffness_n_per_m: 5000.0,
            damping_ns_per_m: 150.0,
            margin_m: 0.05,
        }
    }
}

/// A face in the world: a point on it, its inward normal (into the object), its tangent, and
/// half its extent along the tangent; with the velocity of the face's material at the contact.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WorldFace {
    /// The face's centre (m).
    pub centre: [f64; 2],
    /// Inward unit normal: the direction the robot pushes.
    pub normal: [f64; 2],
    /// Unit tangent.
    pub tangent: [f64; 2],
    /// Half the face's length (m).
    pub half_extent: f64,
}

/// The contact of a front with a face, if they touch: the force magnitude along the inward
/// normal (on the object; its reaction acts on the robot) and where it acts (the front's
/// projection onto the face).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FaceContact {
    /// Force magnitude (N, >= 0).
    pub force_n: f64,
    /// Penetration (m).
    pub penetration_m: f64,
    /// Contact point on the face (world, m).
    pub point: [f64; 2],
}

/// Contact force between a robot front at `front` moving at `front_velocity` and `face`, whose
/// material at the contact moves at `face_velocity`.
pub fn face_contact(
    settings: &FaceContactSettings,
    face: &WorldFace,
    front: [f64; 2],
    front_velocity: [f64; 2],
    face_velocity: [f64; 2],
) -> Option<FaceContact> {
    let rel = [front[0] - face.centre[0], front[1] - face.centre[1]];
    let pen = rel[0] * face.normal[0] + rel[1] * face.normal[1];
    let along = rel[0] * face.tangent[0] + rel[1] * face.tangent[1];
    if pen <= 0.0 || along.abs() > face.half_extent + settings.margin_m {
        return None;
    }
    let rate = (front_velocity[0] - face_velocity[0]) * face.normal[0]
        + (front_velocity[1] - face_velocity[1]) * face.normal[1];
    let force = (settings.stiffness_n_per_m * pen + settings.damping_ns_per_m * rate).max(0.0);
    let a = along.clamp(-face.half_extent, face.half_extent);
    Some(FaceContact {
        force_n: force,
        penetration_m: pen,
        point: [
            face.centre[0] + a * face.tangent[0],
            face.centre[1] + a * face.tangent[1],
        ],
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn wall() -> WorldFace {
        WorldFace {
            centre: [1.0, 0.0],
            normal: [1.0, 0.0],
            tangent: [0.0, 1.0],
            half_extent: 0.25,
        }
    }

    #[test]
    fn spring_damper_unilateral_and_bounded_by_the_face() {
        let s = FaceContactSettings::default();
        assert!(face_contact(&s, &wall(), [0.99, 0.0], [0.0; 2], [0.0; 2]).is_none());
        let c = face_contact(&s, &wall(), [1.01, 0.1], [0.0; 2], [0.0; 2]).unwrap();
        assert!((c.force_n - 50.0).abs() < 1e-9);
        assert_eq!(c.point, [1.0, 0.1]);
        // Separating fast: the damper would pull, the contact does not.
        let c = face_contact(&s, &wall(), [1.001, 0.0], [-1.0, 0.0], [0.0; 2]).unwrap();
        assert_eq!(c.force_n, 0.0);
        // Past the face's end (plus margin): no contact.
        assert!(face_contact(&s, &wall(), [1.01, 0.31], [0.0; 2], [0.0; 2]).is_none());
        // The face moving away at the front's speed: no damping force.
        let c = face_contact(&s, &wall(), [1.01, 0.0], [0.3, 0.0], [0.3, 0.0]).unwrap();
        assert!((c.force_n - 50.0).abs() < 1e-9);
    }
}
