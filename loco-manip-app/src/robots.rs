//! Quadruped robot models and where a robot stands on the object's faces (SPEC 3.3, 4).

use serde::{Deserialize, Serialize};

/// The robot models the stack knows (SPEC 4; masses of the published controller).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RobotKind {
    /// Unitree A1.
    A1,
    /// Unitree Aliengo.
    Aliengo,
    /// Unitree Go1.
    Go1,
}

/// Physical data of one robot model, from the manufacturers' published values.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobotModel {
    /// Which robot.
    pub kind: RobotKind,
    /// Total mass (kg), as the published controller models it.
    pub mass_kg: f64,
    /// Trunk principal inertia (kg m^2) about the body x, y, z axes.
    pub trunk_inertia: [f64; 3],
    /// Hip positions (x, y) from the trunk centre, legs ordered FR, FL, RR, RL.
    pub hip_offsets: [[f64; 2]; 4],
    /// Nominal standing height of the trunk centre (m).
    pub nominal_height_m: f64,
    /// Footprint (length along the body x, width) of the standing robot (m): trunk and legs.
    pub footprint_m: [f64; 2],
    /// Distance from the robot's centre to its pushing surface, `l_i` of SPEC 3.3 (m).
    pub push_offset_m: f64,
    /// Longest hip-to-foot distance (thigh plus calf, m): a foot farther away cannot push.
    pub leg_reach_m: f64,
    /// Lateral offset of the thigh from the hip (m): a standing foot is this far outside its hip.
    pub thigh_offset_m: f64,
    /// Mass of the trunk alone (kg); the rest of `mass_kg` is in the legs.
    pub trunk_mass_kg: f64,
}

impl RobotModel {
    /// The model's data.
    pub fn of(kind: RobotKind) -> RobotModel {
        match kind {
            RobotKind::A1 => RobotModel {
                kind,
                mass_kg: 12.0,
                trunk_inertia: [0.0168, 0.0565, 0.0647],
                hip_offsets: hips(0.1805, 0.047),
                nominal_height_m: 0.30,
                footprint_m: [0.50, 0.30],
                push_offset_m: 0.27,
                leg_reach_m: 0.40,
                thigh_offset_m: 0.0838,
                trunk_mass_kg: 4.71,
            },
            RobotKind::Aliengo => RobotModel {
                kind,
                mass_kg: 20.0,
                trunk_inertia: [0.0875, 1.293, 1.338],
                hip_offsets: hips(0.2399, 0.051),
                nominal_height_m: 0.35,
                footprint_m: [0.65, 0.31],
                push_offset_m: 0.35,
                leg_reach_m: 0.50,
                thigh_offset_m: 0.0830,
                trunk_mass_kg: 9.04,
            },
            RobotKind::Go1 => RobotModel {
                kind,
                mass_kg: 12.84,
                trunk_inertia: [0.0792, 0.2085, 0.2265],
                hip_offsets: hips(0.1881, 0.04675),
                nominal_height_m: 0.30,
                footprint_m: [0.59, 0.22],
                push_offset_m: 0.31,
                leg_reach_m: 0.426,
                thigh_offset_m: 0.0800,
                trunk_mass_kg: 5.20,
            },
        }
    }

    /// Principal inertia of the whole standing robot about its centre of mass (kg m^2): the
    /// trunk's plus its legs' mass as four point masses below the thighs at half the standing
    /// height. The simulator's body uses it; the controller models the trunk's alone, as the
    /// published controllers do (their legs are not massless either).
    pub fn whole_body_inertia(&self) -> [f64; 3] {
        let leg = (self.mass_kg - self.trunk_mass_kg).max(0.0) / 4.0;
        let x = self.hip_offsets[0][0].abs();
        let y = self.hip_offsets[0][1].abs() + self.thigh_offset_m;
        let z = 0.5 * self.nominal_height_m;
        [
            self.trunk_inertia[0] + 4.0 * leg * (y * y + z * z),
            self.trunk_inertia[1] + 4.0 * leg * (x * x + z * z),
            self.trunk_inertia[2] + 4.0 * leg * (x * x + y * y),
        ]
    }

    /// Nominal stance foot positions (x, y) from the trunk centre: below the hips, the thigh
    /// offset outward; legs ordered FR, FL, RR, RL.
    pub fn nominal_feet(&self) -> [[f64; 2]; 4] {
        std::array::from_fn(|i| {
            let h = self.hip_offsets[i];
            [h[0], h[1] + self.thigh_offset_m * h[1].signum()]
        })
    }

    /// Largest push a trotting robot can hold with its controller's friction `mu`, pushing at
    /// its trunk's height: the feet's horizontal force `F` pitches the trunk by `F h`, which the
    /// diagonal pair can only balance by loading its rear foot; with the push split evenly over
    /// the pair (no yaw moment) the front foot's friction limit gives
    /// `F <= mu m g / (1 + mu h / L)` (`h` the trunk height, `L` the hips' half length).
    /// A1 about 35 N, Aliengo about 63 N, Go1 about 39 N at `mu = 0.6`: below `mu m g`.
    pub fn trot_push_capacity(&self, mu: f64, gravity: f64) -> f64 {
        let l = self.hip_offsets[0][0].abs();
        mu * self.mass_kg * gravity / (1.0 + mu * self.nominal_height_m / l)
    }

    /// Radius of the circle that encloses the robot's footprint (enters `R_jr`).
    pub fn footprint_radius_m(&self) -> f64 {
        0.5 * self.footprint_m[0].hypot(self.footprint_m[1])
    }
}

fn hips(x: f64, y: f64) -> [[f64; 2]; 4] {
    [[x, -y], [x, y], [-x, -y], [-x, y]]
}

/// A face of the object's rectangular footprint, named by its outward normal in the body frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Face {
    /// The face at `x = -length/2`; a robot there pushes along `+x`.
    #[serde(rename = "-x")]
    MinusX,
    /// The face at `x = +length/2`; a robot there pushes along `-x`.
    #[serde(rename = "+x")]
    PlusX,
    /// The face at `y = -width/2`; a robot there pushes along `+y`.
    #[serde(rename = "-y")]
    MinusY,
    /// The face at `y = +width/2`; a robot there pushes along `-y`.
    #[serde(rename = "+y")]
    PlusY,
}

impl Face {
    /// Inward unit normal `n_i` in the body frame: the direction a robot on this face pushes.
    pub fn inward_normal(self) -> [f64; 2] {
        match self {
            Face::MinusX => [1.0, 0.0],
            Face::PlusX => [-1.0, 0.0],
            Face::MinusY => [0.0, 1.0],
            Face::PlusY => [0.0, -1.0],
        }
    }

    /// Tangent `t_i = rot90(n_i)` in the body frame: the direction in which `d_i` grows.
    pub fn tangent(self) -> [f64; 2] {
        let n = self.inward_normal();
        [-n[1], n[0]]
    }

    /// Centre of the face in the body frame for a footprint of `length` x `width`.
    pub fn centre(self, length: f64, width: f64) -> [f64; 2] {
        match self {
            Face::MinusX => [-0.5 * length, 0.0],
            Face::PlusX => [0.5 * length, 0.0],
            Face::MinusY => [0.0, -0.5 * width],
            Face::PlusY => [0.0, 0.5 * width],
        }
    }

    /// Half the face's extent along its tangent.
    pub fn half_extent(self, length: f64, width: f64) -> f64 {
        match self {
            Face::MinusX | Face::PlusX => 0.5 * width,
            Face::MinusY | Face::PlusY => 0.5 * length,
        }
    }

    /// The scenario-file spelling of the face.
    pub fn name(self) -> &'static str {
        match self {
            Face::MinusX => "-x",
            Face::PlusX => "+x",
            Face::MinusY => "-y",
            Face::PlusY => "+y",
        }
    }
}

/// Where robot `i` pushes the object: body-frame contact geometry of SPEC 3.3.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactSite {
    /// Inward unit normal `n_i` (body frame).
    pub normal: [f64; 2],
    /// Tangent `t_i` (body frame).
    pub tangent: [f64; 2],
    /// Contact origin `r_io` (body frame, from `p`).
    pub origin: [f64; 2],
    /// Distance `l_i` from the robot's centre to its pushing surface.
    pub standoff: f64,
}

impl ContactSite {
    /// Contact point `r_i = r_io + d t_i` in the body frame.
    pub fn point(&self, d: f64) -> [f64; 2] {
        [
            self.origin[0] + d * self.tangent[0],
            self.origin[1] + d * self.tangent[1],
        ]
    }

    /// The robot's centre in the body frame when its contact is at `d`: `r_i - l_i n_i`.
    pub fn robot_centre(&self, d: f64) -> [f64; 2] {
        let r = self.point(d);
        [
            r[0] - self.standoff * self.normal[0],
            r[1] - self.standoff * self.normal[1],
        ]
    }
}
