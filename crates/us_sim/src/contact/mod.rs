//! Probe-tissue contact: the wrench the tissue applies to the probe, measured
//! by a simulated 6-axis force/torque sensor, and the gel coupling along the array.
//!
//! # Why the reaction is computed here and not by rapier
//!
//! A rapier kinematic body pressed into a fixed collider reports 0 N
//! (DESIGN.md, "Known facts"), and a rigid-contact solver has no notion of
//! soft tissue anyway. So rapier/parry supply the geometry only: the scene
//! holds the skin as a fixed triangle-mesh collider and the probe as a
//! kinematic (position-driven) body with a convex nose and a handle; parry
//! point projection gives each face sample its penetration depth and local
//! skin normal; the tissue law below turns that into forces.
//!
//! # Model
//!
//! The transducer face ([`ProbeFace`]) is sampled as equal-area elements
//! (default 16 along the array x 5 across it). For an element at penetration
//! `d_i` (distance below the skin along the local normal) with indentation
//! rate `v_i`, the tissue pushes along the outward skin normal with
//!
//! `f_n,i = max(0, w_i [F(d_i) + c v_i])`, `F(d) = k d (1 + (d / d_ref)^p)`,
//!
//! `w_i` the element's share of the face area, `k`, `p`, `d_ref`, `c` from
//! [`ContactConfig`]. This is an elastic (Winkler) foundation: a face pressed
//! uniformly into flat skin follows the whole-face law `F(d) + c v` exactly;
//! a convex face touches on a footprint that grows with depth. Tangentially
//! each element carries a bristle-model Coulomb friction: a stuck element
//! stretches a spring whose force reaches `mu f_n,i` after
//! [`law::PRESLIDING_DISPLACEMENT_M`], after which it slips with `mu f_n,i`
//! opposing the sliding. The anchors of these springs are the stick/slip
//! state and are part of [`ContactSnapshot`].
//!
//! Element forces and their moments about the sensor origin sum into the true
//! wrench, expressed in `ft_sensor`. The sensor adds a constant force bias and
//! seeded Gaussian noise (ChaCha8, deterministic given the seed).
//!
//! A step allocates nothing. Face samples track their nearest skin triangle
//! from step to step (see `geometry.rs`); parry's BVH answers only cold
//! queries (first contact, jumps). `examples/bench_contact.rs` measures about
//! 12 us of CPU per in-contact step (release, 80 samples, 79k-triangle skin,
//! shared 2-core VM) against 235 us with BVH queries every step, and 0.5 us
//! lifted off.

pub mod face;
mod geometry;
pub mod law;
pub mod skin;

use nalgebra::{Isometry3, Point3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use rapier3d::parry::shape::Cuboid;

use geometry::{SkinGeometry, NO_TRIANGLE};
use rapier3d::prelude::{
    ColliderBuilder, ColliderHandle, ColliderSet, Pose, RigidBodyBuilder, RigidBodyHandle,
    RigidBodySet, SharedShape,
};
use us_core::config::ContactConfig;
use us_core::types::Wrench;

pub use face::{ProbeFace, MAX_LATERAL_SAMPLES};
pub use skin::SkinSurface;

/// Longest time step `step` accepts, s (the servo step is 2 ms; 1 s is a guard against unit mix-ups).
pub const MAX_DT_S: f64 = 1.0;

/// A contact model that could not be built or stepped, with what was expected.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ContactError {
    /// The skin mesh is unusable.
    #[error("invalid skin surface: {0}")]
    InvalidSkin(String),
    /// The probe face description is unusable.
    #[error("invalid probe face: {0}")]
    InvalidFace(String),
    /// A contact parameter is out of range.
    #[error("invalid contact config: `{key}` = {value}; expected {allowed}")]
    InvalidConfig {
        /// Dotted key, e.g. `contact.stiffness_n_per_m`.
        key: String,
        /// The value found.
        value: String,
        /// What is allowed.
        allowed: String,
    },
    /// A pose is not finite.
    #[error("invalid pose `{name}`: {reason}")]
    InvalidPose {
        /// Which pose (`probe_in_sensor`, `probe_in_world`).
        name: &'static str,
        /// What is wrong.
        reason: String,
    },
    /// A time step is not usable.
    #[error("invalid time step dt = {0} s; expected a finite number in (0, 1] s")]
    InvalidDt(f64),
    /// A snapshot taken from a model with a different face.
    #[error("snapshot does not fit this model: {0}")]
    SnapshotMismatch(String),
}

/// What the contact looks like after one step.
///
/// `Copy` and fixed-size so that a step allocates nothing; the coupling is
/// read through [`ContactState::coupling`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContactState {
    /// True wrench of the tissue on the probe, in `ft_sensor`, about the sensor origin.
    pub true_wrench: Wrench,
    /// What the F/T sensor reports: true wrench + force bias + Gaussian noise, in `ft_sensor`.
    pub measured_wrench: Wrench,
    /// Magnitude of the summed normal (pressure) forces, N.
    pub normal_force_n: f64,
    /// Magnitude of the summed tangential (friction) forces, N.
    pub friction_force_n: f64,
    /// Deepest penetration of a face sample below the skin, m (0 without contact).
    pub max_penetration_m: f64,
    /// Fraction of the face area in contact, [0, 1].
    pub contact_fraction: f64,
    /// Fraction of the contacting area that is slipping (not stuck), [0, 1].
    pub sliding_fraction: f64,
    /// True when the probe housing behind the face intersects the skin:
    /// indentation is beyond what the face model covers.
    pub housing_contact: bool,
    coupling: [f32; MAX_LATERAL_SAMPLES],
    n_lateral: usize,
}

impl ContactState {
    fn zero(n_lateral: usize) -> Self {
        Self {
            true_wrench: Wrench::default(),
            measured_wrench: Wrench::default(),
            normal_force_n: 0.0,
            friction_force_n: 0.0,
            max_penetration_m: 0.0,
            contact_fraction: 0.0,
            sliding_fraction: 0.0,
            housing_contact: false,
            coupling: [0.0; MAX_LATERAL_SAMPLES],
            n_lateral,
        }
    }

    /// Gel coupling per lateral sample (-x end first), each in [0, 1]; see [`ContactModel::coupling`].
    pub fn coupling(&self) -> &[f32] {
        &self.coupling[..self.n_lateral]
    }
}

/// Stick/slip and rate state of one face element.
#[derive(Clone, Copy, Debug, PartialEq)]
struct ElementState {
    /// Penetration at the previous step, m (0 when not in contact).
    depth: f64,
    /// World point the element's friction spring is anchored to.
    anchor: Vector3<f64>,
    /// In contact at the previous step.
    in_contact: bool,
    /// Slipping at the previous step.
    sliding: bool,
    /// Nearest skin triangle at the previous step (where the next search starts).
    triangle: u32,
}

const FREE_ELEMENT: ElementState = ElementState {
    depth: 0.0,
    anchor: Vector3::new(0.0, 0.0, 0.0),
    in_contact: false,
    sliding: false,
    triangle: NO_TRIANGLE,
};

/// Readings averaged when the sensor is tared in air: 64 at 500 Hz is 0.13 s, and
/// leaves noise / 8 of residual per axis.
pub const TARE_READINGS: usize = 64;

/// Salt of the tare's own noise stream.
const TARE_STREAM: u64 = 0x7461_7265_5f69_6e5f;

/// Everything a [`ContactModel`] carries from step to step: restoring it
/// continues bit-identically (friction anchors, previous depths, noise RNG).
#[derive(Clone, Debug, PartialEq)]
pub struct ContactSnapshot {
    elements: Vec<ElementState>,
    rng: ChaCha8Rng,
    centre_triangle: u32,
    housing_triangles: [u32; 8],
    has_previous: bool,
    steps: u64,
    last: ContactState,
    /// The sensor's zero-load force reading of this episode, in `ft_sensor`, N.
    tare: Vector3<f64>,
}

impl ContactSnapshot {
    /// Number of steps taken since the last reset.
    pub fn steps(&self) -> u64 {
        self.steps
    }
}

/// Probe-tissue contact with a simulated 6-axis F/T sensor (see the module docs).
pub struct ContactModel {
    bodies: RigidBodySet,
    colliders: ColliderSet,
    skin_collider: ColliderHandle,
    probe_body: RigidBodyHandle,
    probe_collider: ColliderHandle,
    housing_corners: [Point3<f64>; 8],
    handle_reach: f64,
    face: ProbeFace,
    face_reach: f64,
    geometry: SkinGeometry,
    probe_in_sensor: Isometry3<f64>,
    sensor_in_probe: Isometry3<f64>,
    cfg: ContactConfig,
    seed: u64,
    state: ContactSnapshot,
}

fn check_param(key: &str, v: f64, lo: f64, hi: f64) -> Result<(), ContactError> {
    if v.is_finite() && v >= lo && v <= hi {
        Ok(())
    } else {
        Err(ContactError::InvalidConfig {
            key: key.to_string(),
            value: v.to_string(),
            allowed: format!("a finite number in [{lo}, {hi}]"),
        })
    }
}

/// The ranges `us_core::config::Config::validate` enforces, checked again
/// because a `ContactConfig` can be built without going through a file.
fn check_config(c: &ContactConfig) -> Result<(), ContactError> {
    check_param("contact.stiffness_n_per_m", c.stiffness_n_per_m, 1.0, 1e6)?;
    check_param(
        "contact.stiffening_exponent",
        c.stiffening_exponent,
        0.0,
        10.0,
    )?;
    check_param(
        "contact.stiffening_depth_m",
        c.stiffening_depth_m,
        1e-4,
        1.0,
    )?;
    check_param("contact.damping_n_s_per_m", c.damping_n_s_per_m, 0.0, 1e5)?;
    check_param(
        "contact.friction_coefficient",
        c.friction_coefficient,
        0.0,
        10.0,
    )?;
    check_param("contact.force_noise_n", c.force_noise_n, 0.0, 100.0)?;
    check_param("contact.torque_noise_nm", c.torque_noise_nm, 0.0, 10.0)?;
    check_param("contact.force_bias_n", c.force_bias_n, -100.0, 100.0)?;
    Ok(())
}

fn check_iso(name: &'static str, iso: &Isometry3<f64>) -> Result<(), ContactError> {
    let t = iso.translation.vector;
    let q = iso.rotation.quaternion();
    if t.iter().all(|v| v.is_finite()) && q.coords.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(ContactError::InvalidPose {
            name,
            reason: format!(
                "translation {:?}, rotation [w,x,y,z] = [{}, {}, {}, {}]; expected finite values",
                t.as_slice(),
                q.w,
                q.i,
                q.j,
                q.k
            ),
        })
    }
}

/// nalgebra (f64) isometry to the f32 glam pose rapier/parry use.
fn to_pose(iso: &Isometry3<f64>) -> Pose {
    let t = iso.translation.vector;
    let q = iso.rotation.quaternion();
    Pose::from_parts(
        rapier3d::math::Vector::new(t.x as f32, t.y as f32, t.z as f32),
        rapier3d::math::Rotation::from_xyzw(q.i as f32, q.j as f32, q.k as f32, q.w as f32)
            .normalize(),
    )
}

fn to_glam(p: &Point3<f64>) -> rapier3d::math::Vector {
    rapier3d::math::Vector::new(p.x as f32, p.y as f32, p.z as f32)
}

impl ContactModel {
    /// Builds the rapier scene (skin fixed, probe kinematic) and the contact
    /// model. `probe_in_sensor` is the pose of the `probe` frame in
    /// `ft_sensor` (from the URDF); `seed` seeds the sensor noise.
    pub fn new(
        skin: SkinSurface,
        probe_face: ProbeFace,
        probe_in_sensor: Isometry3<f64>,
        cfg: &ContactConfig,
        seed: u64,
    ) -> Result<Self, ContactError> {
        check_config(cfg)?;
        check_iso("probe_in_sensor", &probe_in_sensor)?;
        let mut bodies = RigidBodySet::new();
        let mut colliders = ColliderSet::new();
        let skin_collider = colliders.insert(Self::skin_collider_builder(&skin)?);

        // The probe collider: convex hull of the face samples and the handle's
        // front rectangle (the nose), plus the handle cuboid behind it.
        let he = probe_face.handle_half_extents_m();
        let hz = probe_face.handle_center_z_m();
        let mut nose: Vec<_> = probe_face.points().iter().map(to_glam).collect();
        for (sx, sy) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
            nose.push(to_glam(&Point3::new(sx * he.x, sy * he.y, hz + he.z)));
        }
        let nose = SharedShape::convex_hull(&nose).ok_or_else(|| {
            ContactError::InvalidFace("the face points span no volume with the handle".into())
        })?;
        let handle_pose = Pose::from_translation(rapier3d::math::Vector::new(0.0, 0.0, hz as f32));
        let handle = Cuboid::new(rapier3d::math::Vector::new(
            he.x as f32,
            he.y as f32,
            he.z as f32,
        ));
        let probe_shape = SharedShape::compound(vec![
            (Pose::IDENTITY, nose),
            (handle_pose, SharedShape::new(handle)),
        ]);
        let probe_body = bodies.insert(RigidBodyBuilder::kinematic_position_based().build());
        let probe_collider = colliders.insert_with_parent(
            ColliderBuilder::new(probe_shape).sensor(true).build(),
            probe_body,
            &mut bodies,
        );

        let n_lateral = probe_face.n_lateral();
        let n = probe_face.points().len();
        let face_reach = probe_face.bound_radius_m();
        let mut model = Self {
            bodies,
            colliders,
            skin_collider,
            probe_body,
            probe_collider,
            housing_corners: std::array::from_fn(|k| {
                let sign = |bit: usize| if k & bit == 0 { -1.0 } else { 1.0 };
                Point3::new(sign(1) * he.x, sign(2) * he.y, hz + sign(4) * he.z)
            }),
            handle_reach: hz.abs() + he.norm(),
            face: probe_face,
            face_reach,
            geometry: SkinGeometry::new(&skin),
            probe_in_sensor,
            sensor_in_probe: probe_in_sensor.inverse(),
            cfg: cfg.clone(),
            seed,
            state: ContactSnapshot {
                elements: vec![FREE_ELEMENT; n],
                rng: ChaCha8Rng::seed_from_u64(seed),
                centre_triangle: NO_TRIANGLE,
                housing_triangles: [NO_TRIANGLE; 8],
                has_previous: false,
                steps: 0,
                last: ContactState::zero(n_lateral),
                tare: Vector3::zeros(),
            },
        };
        model.state.tare = model.tare_in_air(seed);
        Ok(model)
    }

    fn skin_collider_builder(skin: &SkinSurface) -> Result<ColliderBuilder, ContactError> {
        let vertices = skin.vertices().iter().map(to_glam).collect();
        ColliderBuilder::trimesh(vertices, skin.indices().to_vec())
            .map_err(|e| ContactError::InvalidSkin(format!("parry rejected the mesh: {e:?}")))
    }

    /// Swaps in a new skin (a new patient), rebuilding the scene, and resets the contact state.
    pub fn replace_skin(&mut self, skin: SkinSurface) -> Result<(), ContactError> {
        *self = Self::new(
            skin,
            self.face.clone(),
            self.probe_in_sensor,
            &self.cfg,
            self.seed,
        )?;
        Ok(())
    }

    /// Clears contact state and restarts the sensor noise from the construction seed.
    pub fn reset(&mut self) {
        self.reset_with_seed(self.seed);
    }

    /// Clears contact state and reseeds the sensor noise (one seed per episode).
    pub fn reset_with_seed(&mut self, seed: u64) {
        self.seed = seed;
        self.state.elements.fill(FREE_ELEMENT);
        self.state.rng = ChaCha8Rng::seed_from_u64(seed);
        self.state.centre_triangle = NO_TRIANGLE;
        self.state.housing_triangles = [NO_TRIANGLE; 8];
        self.state.has_previous = false;
        self.state.steps = 0;
        self.state.last = ContactState::zero(self.face.n_lateral());
        self.state.tare = self.tare_in_air(seed);
    }

    /// The zero-load reading an F/T sensor is tared with before contact: the mean of
    /// [`TARE_READINGS`] readings with the probe in air (bias plus noise / 8), drawn from
    /// a stream of its own so the episode's measurement noise is unchanged.
    fn tare_in_air(&self, seed: u64) -> Vector3<f64> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ TARE_STREAM);
        let (b, fs) = (self.cfg.force_bias_n, self.cfg.force_noise_n);
        let mut sum = Vector3::zeros();
        for _ in 0..TARE_READINGS {
            let n: [f64; 3] = std::array::from_fn(|_| rng.sample(StandardNormal));
            sum += Vector3::new(b + fs * n[0], b + fs * n[1], b + fs * n[2]);
        }
        sum / TARE_READINGS as f64
    }

    /// The last measured force minus this episode's tare, in `ft_sensor`, N: what a
    /// controller zeroed before contact reads (bias-free up to noise / 8).
    pub fn tared_force(&self) -> Vector3<f64> {
        self.state.last.measured_wrench.force - self.state.tare
    }

    /// Distance of the farthest face point from the probe origin, m.
    pub fn face_reach_m(&self) -> f64 {
        self.face_reach
    }

    /// The state to hand to [`ContactModel::restore`] (a plain clone).
    pub fn snapshot(&self) -> ContactSnapshot {
        self.state.clone()
    }

    /// Continues from `snapshot` exactly as the model it was taken from would.
    pub fn restore(&mut self, snapshot: &ContactSnapshot) -> Result<(), ContactError> {
        if snapshot.elements.len() != self.state.elements.len()
            || snapshot.last.n_lateral != self.face.n_lateral()
        {
            return Err(ContactError::SnapshotMismatch(format!(
                "snapshot has {} face elements and {} lateral samples; this model has {} and {}",
                snapshot.elements.len(),
                snapshot.last.n_lateral,
                self.state.elements.len(),
                self.face.n_lateral()
            )));
        }
        self.state.clone_from(snapshot);
        Ok(())
    }

    /// Advances the contact by `dt` seconds to the probe pose `probe_in_world`.
    ///
    /// # Panics
    /// On a non-finite pose or a `dt` outside (0, [`MAX_DT_S`]]; use
    /// [`ContactModel::try_step`] to get these as errors.
    pub fn step(&mut self, probe_in_world: &Isometry3<f64>, dt: f64) -> ContactState {
        match self.try_step(probe_in_world, dt) {
            Ok(s) => s,
            Err(e) => panic!("ContactModel::step: {e}"),
        }
    }

    /// [`ContactModel::step`] that reports a bad pose or time step as an error.
    pub fn try_step(
        &mut self,
        probe_in_world: &Isometry3<f64>,
        dt: f64,
    ) -> Result<ContactState, ContactError> {
        if !(dt.is_finite() && dt > 0.0 && dt <= MAX_DT_S) {
            return Err(ContactError::InvalidDt(dt));
        }
        check_iso("probe_in_world", probe_in_world)?;
        self.sync_probe(probe_in_world);

        let n_lateral = self.face.n_lateral();
        let n_elevation = self.face.n_elevation();
        let n_points = self.face.points().len();
        let weight = 1.0 / n_points as f64;
        let column_area = self.face.area_m2() / n_lateral as f64;
        let cfg = &self.cfg;
        let mu = cfg.friction_coefficient;
        let c = cfg.damping_n_s_per_m;
        let skin = self.colliders[self.skin_collider]
            .shape()
            .as_trimesh()
            .expect("the skin collider is always a trimesh");
        let st = &mut self.state;

        let sensor_in_world = probe_in_world * self.sensor_in_probe;
        let sensor_origin = sensor_in_world.translation.vector;
        let mut out = ContactState::zero(n_lateral);

        // Gate: the distance field is 1-Lipschitz, so when the face centre is
        // further outside the skin than any face sample is from the centre,
        // no sample can be inside the tissue.
        let centre = Point3::from(probe_in_world.translation.vector);
        // A matrix rotates the 80 face points with half the flops of the quaternion.
        let rotation = probe_in_world.rotation.to_rotation_matrix();
        let centre_depth =
            match self
                .geometry
                .penetration(skin, &centre, st.centre_triangle, f32::MAX)
            {
                Some((d, _, tri)) => {
                    st.centre_triangle = tri;
                    d
                }
                None => f64::NEG_INFINITY,
            };
        if centre_depth < -(self.face_reach + 1e-4) {
            // Out of contact, but keep the nearest triangles: they are still
            // the best place to start searching when the probe comes back.
            for e in &mut st.elements {
                *e = ElementState {
                    triangle: e.triangle,
                    ..FREE_ELEMENT
                };
            }
        } else {
            // Every sample is within |centre_depth| + reach of the skin: a
            // bounded search prunes the mesh's BVH.
            let max_dist = (centre_depth.abs() + self.face_reach + 1e-3) as f32;
            let mut force = Vector3::zeros();
            let mut torque = Vector3::zeros();
            let mut normal_sum = Vector3::zeros();
            let mut friction_sum = Vector3::zeros();
            let (mut n_contact, mut n_sliding) = (0usize, 0usize);
            for col in 0..n_lateral {
                let mut column_force = 0.0;
                for row in 0..n_elevation {
                    let i = col * n_elevation + row;
                    let p = rotation * self.face.points()[i] + centre.coords;
                    let e = &mut st.elements[i];
                    let Some((depth, normal, tri)) =
                        self.geometry.penetration(skin, &p, e.triangle, max_dist)
                    else {
                        *e = FREE_ELEMENT;
                        continue;
                    };
                    if depth <= 0.0 {
                        *e = ElementState {
                            triangle: tri,
                            ..FREE_ELEMENT
                        };
                        continue;
                    }
                    // Indentation rate by finite difference; unknown on the
                    // first step after a reset (no previous pose), so zero.
                    let rate = if st.has_previous {
                        (depth - e.depth) / dt
                    } else {
                        0.0
                    };
                    let elastic = weight * law::tissue_force_n(depth, cfg);
                    let f_n = (elastic + weight * c * rate).max(0.0);
                    column_force += elastic;

                    // Bristle friction: tangential stretch from the anchor,
                    // capped at the pre-sliding displacement (slip drags the anchor).
                    if !e.in_contact {
                        e.anchor = p.coords;
                    }
                    let s = p.coords - e.anchor;
                    let mut s_t = s - normal * s.dot(&normal);
                    let stretch = s_t.norm();
                    let sliding = stretch > law::PRESLIDING_DISPLACEMENT_M;
                    if sliding {
                        s_t *= law::PRESLIDING_DISPLACEMENT_M / stretch;
                        e.anchor = p.coords - s_t;
                    }
                    let f_t = s_t * (-mu * f_n / law::PRESLIDING_DISPLACEMENT_M);

                    let f = normal * f_n + f_t;
                    force += f;
                    torque += (p.coords - sensor_origin).cross(&f);
                    normal_sum += normal * f_n;
                    friction_sum += f_t;
                    n_contact += 1;
                    n_sliding += sliding as usize;
                    out.max_penetration_m = out.max_penetration_m.max(depth);
                    e.depth = depth;
                    e.triangle = tri;
                    e.in_contact = true;
                    e.sliding = sliding;
                }
                out.coupling[col] = law::coupling_from_pressure(column_force / column_area);
            }
            let r_inv = sensor_in_world.rotation.inverse();
            out.true_wrench = Wrench {
                force: r_inv * force,
                torque: r_inv * torque,
            };
            out.normal_force_n = normal_sum.norm();
            out.friction_force_n = friction_sum.norm();
            out.contact_fraction = n_contact as f64 / n_points as f64;
            out.sliding_fraction = if n_contact > 0 {
                n_sliding as f64 / n_contact as f64
            } else {
                0.0
            };
            if centre_depth > -(self.handle_reach + 1e-4) {
                // The deepest point of a box below a (locally flat) skin is
                // one of its corners: the housing touches when a corner does.
                for (corner, tri) in self.housing_corners.iter().zip(&mut st.housing_triangles) {
                    let p = probe_in_world * corner;
                    if let Some((depth, _, t)) = self.geometry.penetration(skin, &p, *tri, f32::MAX)
                    {
                        *tri = t;
                        out.housing_contact |= depth > 0.0;
                    }
                }
            }
        }

        // Sensor: bias on each force axis plus independent Gaussian noise on
        // all six axes; six draws every step keep the stream aligned.
        let mut noise = [0.0f64; 6];
        for v in &mut noise {
            *v = st.rng.sample(StandardNormal);
        }
        let (fs, ts, b) = (cfg.force_noise_n, cfg.torque_noise_nm, cfg.force_bias_n);
        out.measured_wrench = Wrench {
            force: out.true_wrench.force
                + Vector3::new(b + fs * noise[0], b + fs * noise[1], b + fs * noise[2]),
            torque: out.true_wrench.torque
                + Vector3::new(ts * noise[3], ts * noise[4], ts * noise[5]),
        };
        st.has_previous = true;
        st.steps += 1;
        st.last = out;
        Ok(out)
    }

    /// Moves the kinematic probe body (and its collider) to the commanded pose.
    fn sync_probe(&mut self, probe_in_world: &Isometry3<f64>) {
        let pose = to_pose(probe_in_world);
        if let Some(body) = self.bodies.get_mut(self.probe_body) {
            body.set_next_kinematic_position(pose);
            body.set_position(pose, false);
        }
        if let Some(collider) = self.colliders.get_mut(self.probe_collider) {
            collider.set_position(pose);
        }
    }

    /// Gel coupling per lateral sample after the last step (-x end first), in
    /// [0, 1]: 0 where the face column does not touch the skin, rising
    /// linearly with the column's mean pressure to 1 at
    /// [`law::COUPLING_FULL_PRESSURE_PA`].
    pub fn coupling(&self) -> &[f32] {
        self.state.last.coupling()
    }

    /// The state returned by the last step (all zero after a reset).
    pub fn last_state(&self) -> &ContactState {
        &self.state.last
    }

    /// The sampled transducer face.
    pub fn face(&self) -> &ProbeFace {
        &self.face
    }

    /// The tissue and sensor parameters in use.
    pub fn config(&self) -> &ContactConfig {
        &self.cfg
    }

    /// Pose of the `probe` frame in `ft_sensor`.
    pub fn probe_in_sensor(&self) -> &Isometry3<f64> {
        &self.probe_in_sensor
    }

    /// The rapier colliders (skin, probe) for inspection or scene queries.
    pub fn colliders(&self) -> &ColliderSet {
        &self.colliders
    }

    /// The rapier rigid bodies (the kinematic probe).
    pub fn bodies(&self) -> &RigidBodySet {
        &self.bodies
    }

    /// Handle of the fixed skin collider.
    pub fn skin_collider(&self) -> ColliderHandle {
        self.skin_collider
    }

    /// Handle of the probe collider (convex nose + handle), attached to the kinematic probe body.
    pub fn probe_collider(&self) -> ColliderHandle {
        self.probe_collider
    }

    /// Signed penetration (m, positive inside the tissue) of a `world` point and the outward skin normal there.
    pub fn skin_penetration(&self, point_in_world: &Point3<f64>) -> Option<(f64, Vector3<f64>)> {
        let skin = self.colliders[self.skin_collider].shape().as_trimesh()?;
        self.geometry
            .penetration(skin, point_in_world, NO_TRIANGLE, f32::MAX)
            .map(|(d, n, _)| (d, n))
    }
}

/// Linearly interpolated coupling at the fraction `u` in [0, 1] of the array
/// (0 = -x end, 1 = +x end), for renderers with more scan lines than samples.
pub fn sample_coupling(coupling: &[f32], u: f64) -> f32 {
    let n = coupling.len();
    if n == 0 {
        return 0.0;
    }
    let x = (u.clamp(0.0, 1.0) * n as f64 - 0.5).clamp(0.0, (n - 1) as f64);
    let i = (x.floor() as usize).min(n - 1);
    let j = (i + 1).min(n - 1);
    let t = (x - i as f64) as f32;
    coupling[i] * (1.0 - t) + coupling[j] * t
}
