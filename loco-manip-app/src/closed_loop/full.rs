//! The robots of a `full`-fidelity run (SPEC 5): each a [`Quadruped`] with its own
//! controller, walking on the ground and pushing the object only through the compliant
//! contact between its front and its face ([`face_contact`]); obstacles and other robots push
//! it back when it touches them (and the touch is counted).

use crate::controller::robot::{ControllerSettings, TrunkCommand, TrunkState};
use crate::planner::RobotCommand;
use crate::robots::{ContactSite, Face};
use crate::scenario::Scenario;
use crate::sim::contact::{circle_push_back, ContactSettings};
use crate::sim::geometry::{rect_rect_penetration, rect_rect_signed_distance, Rect};
use crate::sim::quadruped::Quadruped;
use crate::sim::robot_contact::{face_contact, FaceContactSettings, WorldFace};
use crate::sim::trunk::PointForce;
use crate::sim::{AppliedForce, ObjectBody, Obstacle};

/// Fastest sliding of a robot along its face that its command asks for (m/s).
pub const SLIDE_SPEED_MAX: f64 = 0.3;

/// A face of the object in its body frame.
#[derive(Debug, Clone, Copy)]
struct BodyFace {
    centre: [f64; 2],
    normal: [f64; 2],
    tangent: [f64; 2],
    half_extent: f64,
}

/// The team of simulated robots.
pub struct FullTeam {
    robots: Vec<Quadruped>,
    faces: Vec<BodyFace>,
    sizes: Vec<[f64; 2]>,
    contact: FaceContactSettings,
    push_back: ContactSettings,
    commands: Vec<TrunkCommand>,
    command_time: f64,
    measured: Vec<f64>,
    touching_obstacle: Vec<Vec<bool>>,
    touching_robot: Vec<Vec<bool>>,
    /// Robot-obstacle contact events.
    pub robot_obstacle_events: usize,
    /// Robot-robot contact events.
    pub robot_robot_events: usize,
    /// Events of a robot's body (not its pushing pad) running into the object.
    pub robot_object_events: usize,
    touching_object: Vec<bool>,
    /// Robots that fell (counted once each).
    pub fallen: Vec<bool>,
    /// When each robot fell.
    pub fall_times: Vec<Option<f64>>,
    /// Largest push each robot executes (N): the planner's bound `F_max` for it. The bound is
    /// a relaxed barrier in the planner and its commands can exceed it; a robot leaning into
    /// 107 N (Fig. 10, a 70 N bound) pitched over.
    max_push_n: Vec<f64>,
    external: Vec<PointForce>,
    /// Each robot's touchdown points (world).
    pub footholds: Vec<Vec<[f64; 2]>>,
    /// The first robot whose state became non-finite, with the time.
    pub diverged: Option<(usize, f64)>,
}

fn rotate(q: [f64; 3], v: [f64; 2]) -> [f64; 2] {
    let (s, c) = q[2].sin_cos();
    [c * v[0] - s * v[1], s * v[0] + c * v[1]]
}

fn to_world(q: [f64; 3], v: [f64; 2]) -> [f64; 2] {
    let r = rotate(q, v);
    [q[0] + r[0], q[1] + r[1]]
}

impl FullTeam {
    /// The scenario's robots standing behind their contact origins (d clamped into the
    /// allowed range), facing their faces, at rest.
    pub fn new(scenario: &Scenario, sites: &[ContactSite], physics_dt: f64) -> Self {
        let q = scenario.object.start;
        let (length, width) = (scenario.object.length(), scenario.object.width());
        let mut robots = Vec::new();
        let mut faces = Vec::new();
        let mut sizes = Vec::new();
        for (spec, site) in scenario.robots.iter().zip(sites) {
            let model = spec.model_data();
            let d0 = 0.0f64.clamp(spec.d_range_m[0], spec.d_range_m[1]);
            let centre = to_world(q, site.robot_centre(d0));
            let n = rotate(q, site.normal);
            let yaw = n[1].atan2(n[0]);
            let mut settings = ControllerSettings::for_robot(spec.model).with_gait(spec.gait);
            settings.mpc_rate_hz = spec.mpc_rate_hz;
            settings.push_feedback_time_s = spec.push_feedback_time_s;
            settings.qp_tolerance = spec.qp_tolerance;
            robots.push(Quadruped::new(
                model,
                settings,
                [centre[0], centre[1], yaw],
                spec.foot_friction,
                physics_dt,
                None,
            ));
            let face: Face = spec.face;
            faces.push(BodyFace {
                centre: face.centre(length, width),
                normal: face.inward_normal(),
                tangent: face.tangent(),
                half_extent: face.half_extent(length, width),
            });
            sizes.push(model.footprint_m);
        }
        let nr = robots.len();
        let n_obs = scenario.obstacles.len();
        let commands = robots
            .iter()
            .map(|r| {
                let s = r.state();
                TrunkCommand {
                    position: [s.position[0], s.position[1]],
                    yaw: s.rpy[2],
                    ..TrunkCommand::default()
                }
            })
            .collect();
        Self {
            robots,
            faces,
            sizes,
            contact: FaceContactSettings::default(),
            push_back: ContactSettings::default(),
            commands,
            command_time: 0.0,
            measured: vec![0.0; nr],
            touching_obstacle: vec![vec![false; n_obs]; nr],
            touching_robot: vec![vec![false; nr]; nr],
            robot_obstacle_events: 0,
            robot_robot_events: 0,
            robot_object_events: 0,
            touching_object: vec![false; nr],
            fallen: vec![false; nr],
            fall_times: vec![None; nr],
            max_push_n: vec![f64::INFINITY; nr],
            external: Vec::with_capacity(2 + n_obs + nr),
            diverged: None,
            footholds: vec![Vec::new(); nr],
        }
    }

    /// Number of robots.
    pub fn len(&self) -> usize {
        self.robots.len()
    }

    /// Whether the team is empty.
    pub fn is_empty(&self) -> bool {
        self.robots.is_empty()
    }

    /// Robot `i`.
    pub fn robot(&self, i: usize) -> &Quadruped {
        &self.robots[i]
    }

    /// Contact force robot `i` applied to the object at the last step (N).
    pub fn measured_force(&self, i: usize) -> f64 {
        self.measured[i]
    }

    /// Robot `i`'s front (the centre of its pushing surface) in the world plane.
    pub fn robot_front(&self, i: usize) -> [f64; 2] {
        self.robots[i].front()
    }

    /// Robot `i`'s footprint at its true pose.
    pub fn footprint(&self, i: usize) -> Rect {
        let s = self.robots[i].state();
        Rect {
            centre: [s.position[0], s.position[1]],
            yaw: s.rpy[2],
            half: [0.5 * self.sizes[i][0], 0.5 * self.sizes[i][1]],
        }
    }

    /// Limits each robot's executed push to `limits_n` (one value a robot).
    pub fn with_push_limits(mut self, limits_n: &[f64]) -> Self {
        debug_assert_eq!(limits_n.len(), self.max_push_n.len());
        self.max_push_n.copy_from_slice(limits_n);
        self
    }

    /// Takes the planner's commands at time `t`: each robot's desired centre, its velocity,
    /// its yaw, and its push (force along the face's world normal, the known external force of
    /// its MPC).
    pub fn set_commands(&mut self, t: f64, commands: &[RobotCommand], object_q: [f64; 3]) {
        self.command_time = t;
        for (i, c) in commands.iter().enumerate() {
            let n = rotate(object_q, self.faces[i].normal);
            let tw = rotate(object_q, self.faces[i].tangent);
            // The contact point's velocity is the face's motion plus the planned sliding along
            // it; a walking robot follows the sliding only up to SLIDE_SPEED_MAX.
            let rigid = [
                c.contact_velocity_world[0] - c.d_rate * tw[0],
                c.contact_velocity_world[1] - c.d_rate * tw[1],
            ];
            let slide = c.d_rate.clamp(-SLIDE_SPEED_MAX, SLIDE_SPEED_MAX);
            self.commands[i] = TrunkCommand {
                position: c.robot_centre_world,
                velocity: [rigid[0] + slide * tw[0], rigid[1] + slide * tw[1]],
                yaw: c.robot_yaw,
                push_force: {
                    let f = c.force_n.clamp(0.0, self.max_push_n[i]);
                    [f * n[0], f * n[1]]
                },
                push_normal: Some(n),
            };
        }
    }

    /// One physics step at `t`: contacts with the object (their forces appended to
    /// `on_object`), with obstacles and with each other; then every robot steps. `estimate`
    /// turns a robot's true state into what its controller sees.
    pub fn step(
        &mut self,
        t: f64,
        dt: f64,
        object: &ObjectBody,
        obstacles: &[Obstacle],
        on_object: &mut Vec<AppliedForce>,
        mut estimate: impl FnMut(&TrunkState) -> TrunkState,
    ) {
        let q = object.q();
        let qd = object.qdot();
        let nr = self.robots.len();
        for i in 0..nr {
            self.external.clear();
            if self.fallen[i] {
                // A fallen robot lies where it fell: no push, no steps.
                self.measured[i] = 0.0;
                continue;
            }
            let state = self.robots[i].state();
            let front = self.robots[i].front();
            let f = &self.faces[i];
            let face = WorldFace {
                centre: to_world(q, f.centre),
                normal: rotate(q, f.normal),
                tangent: rotate(q, f.tangent),
                half_extent: f.half_extent,
            };
            // Velocity of the robot's front (trunk velocity plus omega x offset) and of the
            // face's material there.
            let r_front = [front[0] - state.position[0], front[1] - state.position[1]];
            let w = state.omega[2];
            let v_front = [
                state.velocity[0] - w * r_front[1],
                state.velocity[1] + w * r_front[0],
            ];
            let r_face = [front[0] - q[0], front[1] - q[1]];
            let v_face = [qd[0] - qd[2] * r_face[1], qd[1] + qd[2] * r_face[0]];
            self.measured[i] = 0.0;
            if let Some(c) = face_contact(&self.contact, &face, front, v_front, v_face) {
                self.measured[i] = c.force_n;
                let fw = [c.force_n * face.normal[0], c.force_n * face.normal[1]];
                let dx = c.point[0] - q[0];
                let dy = c.point[1] - q[1];
                let (s, co) = q[2].sin_cos();
                on_object.push(AppliedForce {
                    point_body: [co * dx + s * dy, -s * dx + co * dy],
                    force_world: fw,
                });
                self.external.push(PointForce {
                    point: [front[0], front[1], state.position[2]],
                    force: [-fw[0], -fw[1], 0.0],
                });
            }
            // The robot's body against the object's (the pad's contact above is the intended
            // one; the footprint ends short of the pad): pushed apart, compliant and
            // frictionless, counted.
            let rect = self.footprint(i);
            let into_object = match rect_rect_penetration(&rect, &object.footprint()) {
                Some((depth, n)) => {
                    let mag = self.push_back.stiffness_n_per_m * depth;
                    let f = [mag * n[0], mag * n[1]];
                    self.external.push(PointForce {
                        point: state.position,
                        force: [f[0], f[1], 0.0],
                    });
                    // The reaction acts on the object at the point of its footprint nearest
                    // the robot's centre.
                    let obj = object.footprint();
                    let local = obj.to_local(rect.centre);
                    let clamped = [
                        local[0].clamp(-obj.half[0], obj.half[0]),
                        local[1].clamp(-obj.half[1], obj.half[1]),
                    ];
                    let at = obj.to_world(clamped);
                    let dx = at[0] - q[0];
                    let dy = at[1] - q[1];
                    let (s, co) = q[2].sin_cos();
                    on_object.push(AppliedForce {
                        point_body: [co * dx + s * dy, -s * dx + co * dy],
                        force_world: [-f[0], -f[1]],
                    });
                    true
                }
                None => false,
            };
            if into_object && !self.touching_object[i] {
                self.robot_object_events += 1;
            }
            self.touching_object[i] = into_object;
            // Obstacles push the trunk back.
            let twist = [state.velocity[0], state.velocity[1], state.omega[2]];
            for (j, obs) in obstacles.iter().enumerate() {
                let (centre, vel) = obs.state(t);
                let touching = match circle_push_back(
                    &rect,
                    twist,
                    centre,
                    obs.radius_m,
                    vel,
                    &self.push_back,
                ) {
                    Some(k) => {
                        self.external.push(PointForce {
                            point: [k.point_world[0], k.point_world[1], state.position[2]],
                            force: [k.force_world[0], k.force_world[1], 0.0],
                        });
                        true
                    }
                    None => false,
                };
                if touching && !self.touching_obstacle[i][j] {
                    self.robot_obstacle_events += 1;
                }
                self.touching_obstacle[i][j] = touching;
            }
            // Other robots: counted, and pushed apart along the line between the centres.
            for k in 0..nr {
                if k == i {
                    continue;
                }
                let other = self.footprint(k);
                let dist = rect_rect_signed_distance(&rect, &other);
                let touching = dist < 0.0;
                if touching {
                    let d = [
                        rect.centre[0] - other.centre[0],
                        rect.centre[1] - other.centre[1],
                    ];
                    let nrm = d[0].hypot(d[1]).max(1e-9);
                    let mag = self.push_back.stiffness_n_per_m * (-dist);
                    self.external.push(PointForce {
                        point: state.position,
                        force: [mag * d[0] / nrm, mag * d[1] / nrm, 0.0],
                    });
                }
                if k > i && touching && !self.touching_robot[i][k] {
                    self.robot_robot_events += 1;
                }
                if k > i {
                    self.touching_robot[i][k] = touching;
                }
            }
            let mut cmd = self.commands[i];
            let elapsed = t - self.command_time;
            cmd.position[0] += cmd.velocity[0] * elapsed;
            cmd.position[1] += cmd.velocity[1] * elapsed;
            let seen = estimate(&state);
            self.robots[i].set_measured_push(self.measured[i]);
            let before = self.robots[i].controller().stance();
            // Failures are counted in the controller's statistics (it keeps its last forces).
            let _ = self.robots[i].step(t, dt, &seen, &cmd, &self.external);
            let after = self.robots[i].controller().stance();
            for leg in 0..after.len() {
                if after[leg] && !before[leg] {
                    let f = self.robots[i].controller().feet()[leg];
                    self.footholds[i].push([f[0], f[1]]);
                }
            }
            if !self.robots[i].is_finite() && self.diverged.is_none() {
                self.diverged = Some((i, t));
            }
            if self.robots[i].fallen() && !self.fallen[i] {
                self.fallen[i] = true;
                self.fall_times[i] = Some(t);
            }
        }
    }

    /// Sum of robot `i`'s ground reaction forces at the last step (world, N).
    pub fn ground_force(&self, i: usize) -> [f64; 3] {
        let g = self.robots[i].body().last_ground_forces();
        let mut s = [0.0; 3];
        for f in g {
            for a in 0..3 {
                s[a] += f[a];
            }
        }
        s
    }

    /// Robot `i`'s trunk height (m), roll and pitch (rad).
    pub fn trunk_height_tilt(&self, i: usize) -> [f64; 3] {
        let st = self.robots[i].body().state();
        [st.position[2], st.rpy[0], st.rpy[1]]
    }

    /// Every robot's MPC solve times (ms) and the number of failed solves.
    pub fn mpc_stats(&self) -> (Vec<f64>, usize) {
        let mut ms = Vec::new();
        let mut failures = 0;
        for r in &self.robots {
            let s = r.controller().stats();
            ms.extend_from_slice(&s.solve_ms);
            failures += s.failures;
        }
        (ms, failures)
    }
}
