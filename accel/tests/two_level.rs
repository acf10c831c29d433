//! The two-level accel against brute force over the instances' triangles transformed into
//! world space at the ray's time: closest hit (prim and t) and any hit, for every bottom
//! backend, with static and moving (translating, scaling, rotating) instances.

use glam::{Quat, Vec3};
use rayflow_accel::{
    brute_force_intersect, brute_force_occluded, Accel, AccelKind, InstanceMotion, InstancePose,
    MeshInput, Ray, TwoLevel, TwoLevelInstance,
};

struct Rng(u64);
impl Rng {
    fn f(&mut self) -> f32 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 40) as f32 / (1u64 << 24) as f32
    }
    fn range(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * self.f()
    }
    fn v3(&mut self, lo: f32, hi: f32) -> Vec3 {
        Vec3::new(self.range(lo, hi), self.range(lo, hi), self.range(lo, hi))
    }
    fn unit(&mut self) -> Vec3 {
        loop {
            let v = self.v3(-1.0, 1.0);
            if v.length_squared() > 0.01 && v.length_squared() <= 1.0 {
                return v.normalize();
            }
        }
    }
    fn quat(&mut self) -> Quat {
        Quat::from_axis_angle(self.unit(), self.range(-3.0, 3.0))
    }
}

/// A soup of `n` small triangles in the unit cube around the origin.
fn soup(rng: &mut Rng, n: usize) -> (Vec<Vec3>, Vec<[u32; 3]>) {
    let mut p = Vec::new();
    let mut t = Vec::new();
    for i in 0..n as u32 {
        let c = rng.v3(-1.0, 1.0);
        p.extend([c, c + rng.v3(-0.4, 0.4), c + rng.v3(-0.4, 0.4)]);
        t.push([3 * i, 3 * i + 1, 3 * i + 2]);
    }
    (p, t)
}

fn pose(rng: &mut Rng) -> InstancePose {
    InstancePose {
        translate: rng.v3(-6.0, 6.0),
        rotate: rng.quat(),
        scale: Vec3::new(
            rng.range(0.5, 2.0),
            rng.range(0.5, 2.0),
            rng.range(0.5, 2.0),
        ),
    }
}

struct World {
    meshes: Vec<(Vec<Vec3>, Vec<[u32; 3]>)>,
    instances: Vec<TwoLevelInstance>,
}

fn world(seed: u64) -> World {
    let mut rng = Rng(seed);
    let meshes: Vec<_> = [40, 7, 120].iter().map(|&n| soup(&mut rng, n)).collect();
    let shutter = [0.2, 1.0];
    let mut instances = Vec::new();
    let mut first_prim = 0;
    for i in 0..14u32 {
        let mesh = i % 3;
        let open = pose(&mut rng);
        let close = match i % 4 {
            0 => open, // static
            1 => InstancePose {
                translate: open.translate + rng.v3(-3.0, 3.0),
                ..open
            },
            2 => InstancePose {
                scale: open.scale * rng.range(0.5, 1.5),
                ..open
            },
            _ => pose(&mut rng),
        };
        instances.push(TwoLevelInstance {
            mesh,
            first_prim,
            motion: InstanceMotion {
                open,
                close,
                shutter,
            },
        });
        first_prim += meshes[mesh as usize].1.len() as u32;
    }
    World { meshes, instances }
}

impl World {
    /// Every instance's triangles in world space at `time`, in flattened order.
    fn flatten(&self, time: f32) -> (Vec<Vec3>, Vec<[u32; 3]>) {
        let mut p = Vec::new();
        let mut t = Vec::new();
        for inst in &self.instances {
            let pose = inst.motion.pose_at(time);
            let (mp, mt) = &self.meshes[inst.mesh as usize];
            let base = p.len() as u32;
            assert_eq!(t.len() as u32, inst.first_prim);
            p.extend(mp.iter().map(|&q| pose.to_world(q)));
            t.extend(mt.iter().map(|tri| tri.map(|k| k + base)));
        }
        (p, t)
    }

    fn build(&self, kind: AccelKind) -> TwoLevel {
        let inputs: Vec<MeshInput> = self
            .meshes
            .iter()
            .map(|(p, t)| MeshInput {
                positions: p,
                triangles: t,
            })
            .collect();
        TwoLevel::build(kind, &inputs, self.instances.clone()).unwrap()
    }
}

#[test]
fn closest_and_any_hit_equal_brute_force_at_random_times() {
    let w = world(0x9e3779b97f4a7c15);
    let mut rng = Rng(12345);
    let rays: Vec<(Ray, f32)> = (0..3000)
        .map(|_| {
            let time = rng.range(0.0, 1.2); // also outside the shutter: clamped
            let o = rng.v3(-12.0, 12.0);
            let inst = &w.instances[(rng.f() * w.instances.len() as f32) as usize];
            let target = inst.motion.pose_at(time).translate + rng.v3(-1.0, 1.0);
            let mut r = Ray::new(o, (target - o).normalize());
            if rng.f() < 0.3 {
                r.tmax = rng.range(1.0, 15.0);
            }
            (r, time)
        })
        .collect();
    let reference: Vec<_> = rays
        .iter()
        .map(|(r, time)| {
            let (p, t) = w.flatten(*time);
            (
                brute_force_intersect(&p, &t, r),
                brute_force_occluded(&p, &t, r),
            )
        })
        .collect();
    let hits = reference.iter().filter(|(h, _)| h.is_hit()).count();
    assert!(
        hits > 600,
        "only {hits} of 3000 rays hit: the test aims badly"
    );
    for &kind in AccelKind::all() {
        let accel = w.build(kind);
        let (mut differ, mut any_differ) = (0, 0);
        for ((ray, time), (want, want_any)) in rays.iter().zip(&reference) {
            let got = accel.intersect_at(ray, *time);
            if got.is_hit() != want.is_hit() || got.prim != want.prim {
                differ += 1;
            } else if got.is_hit() {
                let err = (got.t - want.t).abs() / want.t.max(1.0);
                assert!(err < 1e-4, "{kind}: t {} vs brute force {}", got.t, want.t);
            }
            if accel.occluded_at(ray, *time) != *want_any {
                any_differ += 1;
            }
        }
        eprintln!("{kind}: {hits} hits, {differ} closest and {any_differ} any hits differ");
        // Transforming the ray instead of the triangles rounds differently: a ray through
        // an edge may pick the neighbour. Anything beyond a handful is a bug.
        assert!(differ <= 6, "{kind}: {differ} of 3000 closest hits differ");
        assert!(
            any_differ <= 6,
            "{kind}: {any_differ} of 3000 any hits differ"
        );
    }
}

#[test]
fn timeless_queries_see_shutter_open_and_bad_instances_are_errors() {
    let w = world(7);
    let accel = w.build(AccelKind::Bvh2Fast);
    let (p, t) = w.flatten(0.2);
    let mut rng = Rng(99);
    for _ in 0..500 {
        let o = rng.v3(-12.0, 12.0);
        let r = Ray::new(o, (rng.v3(-6.0, 6.0) - o).normalize());
        let (a, b) = (accel.intersect(&r), brute_force_intersect(&p, &t, &r));
        assert_eq!(a.is_hit(), b.is_hit());
        assert_eq!(accel.intersect(&r), accel.intersect_at(&r, 0.2));
    }
    let mut bad = w.instances.clone();
    bad[3].mesh = 9;
    let inputs: Vec<MeshInput> = w
        .meshes
        .iter()
        .map(|(p, t)| MeshInput {
            positions: p,
            triangles: t,
        })
        .collect();
    let e = TwoLevel::build(AccelKind::Bvh2Fast, &inputs, bad)
        .err()
        .unwrap();
    assert!(e.to_string().contains("mesh 9"), "{e}");
    let mut bad = w.instances.clone();
    bad[1].motion.close.translate.x = f32::NAN;
    assert!(TwoLevel::build(AccelKind::Bvh2Fast, &inputs, bad).is_err());
}
