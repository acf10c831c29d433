//! Scene tables in pages (kernels/src/gpu/pages.rs): a device opened with its storage binding
//! lowered (`ContextOptions::max_binding`, the `--gpu-max-binding` flag) splits the node
//! words, the layout's triangles and the scene's triangles into several pages each, and
//! renders the same image as the device with the adapter's own binding, with the same seed,
//! for every GPU walk (one accel each) and for the two-level walk of a scene with instances.

mod common;
mod gpu_common;

use std::sync::Arc;

use gpu_common::render_on;
use rayflow::config::{Accel, Variant};
use rayflow::kernels::gpu::pages::{NODES, TRIANGLES, TRIS};
use rayflow::kernels::gpu::SceneTables;
use rayflow::pipeline::gpu::{AdapterPolicy, ContextOptions, GpuContext, GpuOptions};
use rayflow::render::{Budget, RenderOptions, RenderReport};
use rayflow::scenes::Scene;

/// A device on the tests' adapter with `max_storage_buffer_binding_size` lowered to `bytes`,
/// filling its buffers through staging chunks of 1000 bytes (a multiple of no table's
/// element) where they are larger.
fn small_binding_context(bytes: u64) -> Arc<GpuContext> {
    let name = gpu_common::context().unwrap().info.name.clone();
    let options = ContextOptions {
        adapter: Some(name),
        max_binding: Some(bytes),
        ..ContextOptions::default()
    };
    let mut ctx = GpuContext::with_options(AdapterPolicy::Any, &options)
        .unwrap()
        .expect("the tests' adapter");
    ctx.fill_chunk = 1000;
    assert_eq!(ctx.limits.max_storage_buffer_binding_size, bytes);
    Arc::new(ctx)
}

fn render_with(ctx: Arc<GpuContext>, scene: &Arc<Scene>, v: &Variant) -> RenderReport {
    let o = RenderOptions {
        width: 24,
        height: 24,
        budget: Budget::Spp(2),
        progress: false,
        tile: 16,
        part: None,
    };
    let (r, _) = render_on(ctx, scene.clone(), v, &o, &GpuOptions::default()).unwrap();
    r
}

/// The films agree within float rounding: equal sample counts, and every pixel's sums
/// within a relative 1e-5 (with the same data the paged walk takes the same steps).
fn assert_films_agree(what: &str, a: &RenderReport, b: &RenderReport) {
    assert_eq!(a.film.count, b.film.count, "{what}: sample counts");
    assert_eq!(a.rays_traced, b.rays_traced, "{what}: rays traced");
    let mut identical = 0;
    for (p, q) in a.film.sum.iter().zip(&b.film.sum) {
        let (p, q) = (p.to_array(), q.to_array());
        identical += (p.map(f32::to_bits) == q.map(f32::to_bits)) as usize;
        for k in 0..3 {
            let d = gpu_common::relative_diff(p[k], q[k]);
            assert!(
                d <= 1e-5,
                "{what}: a pixel differs by {d:e} ({p:?} vs {q:?})"
            );
        }
    }
    eprintln!(
        "{what}: {identical} of {} pixels bit-identical, {} rays",
        a.film.sum.len(),
        a.rays_traced
    );
    assert!(
        a.film.image().mean_luminance() > 0.0,
        "{what}: a black image"
    );
}

/// The plan the small device makes for the variant's accel splits `tables`.
fn assert_paged(what: &str, ctx: &GpuContext, scene: &Arc<Scene>, v: &Variant, split: &[usize]) {
    let (res, _) = rayflow::cpu_session::scene_resources(scene.clone(), v, 24, 24).unwrap();
    let tables = SceneTables::build_with(&res, v.accel).unwrap();
    let plan = tables.page_plan(ctx, 0).unwrap();
    let pages = [NODES, TRIS, TRIANGLES].map(|t| plan.tables[t].pages);
    eprintln!(
        "{what}: pages of the node words, layout triangles, scene triangles: {pages:?} ({:?} elements); {} storage buffers",
        [NODES, TRIS, TRIANGLES].map(|t| plan.tables[t].len),
        plan.storage_buffers()
    );
    for &t in split {
        assert!(
            plan.tables[t].pages > 1,
            "{what}: table {t}: {pages:?} pages"
        );
    }
}

#[test]
fn a_scene_split_over_pages_renders_the_unsplit_image_in_every_walk() {
    let Some(ctx) = gpu_or_skip!() else { return };
    // stress:big:20000 (19,924 triangles: 1.9 MB of scene triangles, 0.96 MB of layout
    // triangles) in 192 KiB pages at a 256 KiB binding. The CWBVH's node words (80 bytes a
    // node of 8 children) are a twelfth of the scene triangles': the teapot's split at a
    // 96 KiB binding, where its 16,000 triangles take 16 pages of 1024 (28 storage buffers
    // of lavapipe's 32).
    let big = (
        common::scene_arc("stress:big:20000"),
        small_binding_context(256 << 10),
    );
    let teapot = (
        common::scene_arc("cornell-teapot"),
        small_binding_context(96 << 10),
    );
    for accel in Accel::one_per_walk() {
        let v = common::variant(&[
            &format!("accel=\"{}\"", accel.name()),
            "pool.paths=64",
            "seed=11",
        ]);
        let (name, (scene, small)) = match accel {
            Accel::Cwbvh => ("cornell-teapot", &teapot),
            _ => ("stress:big:20000", &big),
        };
        let what = format!("{name}, accel {}", accel.name());
        assert_paged(&what, small, scene, &v, &[NODES, TRIS, TRIANGLES]);
        let whole = render_with(ctx.clone(), scene, &v);
        let paged = render_with(small.clone(), scene, &v);
        assert_films_agree(&what, &whole, &paged);
    }
}

/// A floor, a lamp and `n` instances of one ball on a grid, every third one moving.
fn instances_scene(n: usize) -> String {
    let mut s = String::from(
        r#"
[camera]
eye = [0, 6, 14]
target = [0, 0.5, 0]
vfov = 50
shutter = [0.25, 1.25]
[material.floor]
kd = [0.6, 0.6, 0.6]
[material.red]
kd = [0.8, 0.2, 0.2]
[material.lamp]
kd = [0, 0, 0]
ke = [8, 8, 8]
[[mesh]]
shape = "box"
min = [-10, -1, -10]
max = [10, 0, 10]
material = "floor"
[[mesh]]
shape = "box"
min = [-2, 6, -2]
max = [2, 6.2, 2]
material = "lamp"
[[mesh]]
shape = "sphere"
radius = 0.3
segments = 24
rings = 12
name = "ball"
material = "red"
prototype = true
"#,
    );
    let side = (n as f64).sqrt().ceil() as usize;
    for k in 0..n {
        let (x, z) = ((k % side) as f32 * 0.8 - 8.0, (k / side) as f32 * 0.8 - 8.0);
        s += &format!("[[instance]]\nmesh = \"ball\"\ntranslate = [{x}, 0.3, {z}]\n");
        if k % 3 == 0 {
            s += &format!("[instance.close]\ntranslate = [{x}, 0.6, {}]\n", z + 0.2);
        }
    }
    s
}

#[test]
fn a_scene_with_instances_split_over_pages_renders_the_unsplit_image() {
    let Some(ctx) = gpu_or_skip!() else { return };
    let small = small_binding_context(16 << 10);
    let scene = Arc::new(common::load_scene_text(
        "gpu_pages_instances",
        &instances_scene(3),
    ));
    let v = common::variant(&["pool.paths=64", "seed=5"]);
    let what = "instances, two-level walk";
    // The scene's triangles hold every instance's (the layout's, each mesh's once): the
    // node words split too, they would need more storage buffers than lavapipe's 32.
    assert_paged(what, &small, &scene, &v, &[TRIS, TRIANGLES]);
    let whole = render_with(ctx.clone(), &scene, &v);
    let paged = render_with(small, &scene, &v);
    assert_films_agree(what, &whole, &paged);
}

/// Hashes element `i` of every table, read through its accessor (node word, layout triangle,
/// scene triangle, material, light), FNV-1a over its words from seed `i`, and adds the hash
/// and xors a second into the table's two words of `output`: an order-free digest of every
/// element that a read from the wrong page or offset changes (the output fits any binding).
const DIGEST: &str = r#"
// #import scene
@group(0) @binding(0) var<storage, read> count: array<u32>;
@group(0) @binding(1) var<storage, read_write> output: array<atomic<u32>>;
fn fnv(h: u32, w: vec4<u32>) -> u32 {
    var x = h;
    for (var k = 0u; k < 4u; k++) {
        x = (x ^ w[k]) * 16777619u;
    }
    return x;
}
fn add(t: u32, h: u32) {
    atomicAdd(&output[2u * t], h);
    atomicXor(&output[2u * t + 1u], (h >> 7u) | (h << 25u));
}
@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    let seed = 2166136261u ^ i;
    if i < count[0] {
        add(0u, fnv(seed, bvh_nodes_get(i)));
    }
    if i < count[1] {
        let v = bvh_tris_get(i);
        add(1u, fnv(fnv(fnv(seed, bitcast<vec4<u32>>(v.v0)), bitcast<vec4<u32>>(v.v1)), bitcast<vec4<u32>>(v.v2)));
    }
    if i < count[2] {
        let t = triangles_get(i);
        var h = fnv(seed, vec4<u32>(bitcast<vec3<u32>>(t.p0), t.material));
        h = fnv(h, vec4<u32>(bitcast<vec3<u32>>(t.p1), bitcast<u32>(t.light_pmf)));
        h = fnv(h, vec4<u32>(bitcast<vec3<u32>>(t.p2), bitcast<u32>(t.area)));
        h = fnv(h, vec4<u32>(bitcast<vec3<u32>>(t.n0), t.light_trail));
        h = fnv(h, vec4<u32>(bitcast<vec3<u32>>(t.n1), t._pad1));
        h = fnv(h, vec4<u32>(bitcast<vec3<u32>>(t.n2), t._pad2));
        add(2u, h);
    }
    if i < count[3] {
        let m = materials_get(i);
        var h = fnv(seed, vec4<u32>(bitcast<vec3<u32>>(m.kd), m.kind));
        h = fnv(h, vec4<u32>(bitcast<vec3<u32>>(m.ks), bitcast<u32>(m.alpha)));
        h = fnv(h, vec4<u32>(bitcast<vec3<u32>>(m.ke), bitcast<u32>(m.ior)));
        h = fnv(h, vec4<u32>(bitcast<u32>(m.p_spec), m.emissive, m.kd_texture, m.normal_texture));
        h = fnv(h, vec4<u32>(bitcast<u32>(m.opacity), m.alpha_mode, bitcast<u32>(m.alpha_cutoff), m.texture_record));
        add(3u, h);
    }
    if i < count[4] {
        let l = lights_get(i);
        var h = fnv(seed, vec4<u32>(bitcast<vec3<u32>>(l.center), bitcast<u32>(l.radius)));
        h = fnv(h, vec4<u32>(bitcast<vec3<u32>>(l.axis), bitcast<u32>(l.phi)));
        h = fnv(h, vec4<u32>(bitcast<vec3<u32>>(l.intensity), bitcast<u32>(l.cdf)));
        h = fnv(h, vec4<u32>(bitcast<u32>(l.cos_theta_o), bitcast<u32>(l.cos_theta_e), bitcast<u32>(l.pmf), l.kind));
        h = fnv(h, vec4<u32>(l.index, l.second, bitcast<u32>(l.cos_outer), bitcast<u32>(l.cos_inner)));
        add(4u, h);
    }
    if i == 0u {
        atomicStore(&output[10], bvh_nodes_len());
    }
}
"#;

/// [`DIGEST`] on the host, from a table's elements as vec4 words (`per` each).
fn digest(words: &[[u32; 4]], per: usize) -> [u32; 2] {
    let fnv = |h: u32, w: [u32; 4]| w.iter().fold(h, |x, &k| (x ^ k).wrapping_mul(16777619));
    let mut d = [0u32; 2];
    for (i, e) in words.chunks(per).enumerate() {
        let h = e.iter().fold(2166136261u32 ^ i as u32, |h, &w| fnv(h, w));
        d[0] = d[0].wrapping_add(h);
        d[1] ^= h.rotate_right(7);
    }
    d
}

/// The Cornell box with 30 materials (one per triangle, round the 30) and 30 point lights
/// more: light records and materials enough to page.
fn many_lights_scene() -> Scene {
    use rayflow::scenes::{PointLight, Vec3};
    let mut s = rayflow::scenes::load_scene("cornell").unwrap();
    let base = s.materials[0].clone();
    let first = s.materials.len() as u32;
    for k in 0..30 {
        let mut m = base.clone();
        m.name = format!("extra {k}");
        m.kd = Vec3::new(0.01 * k as f32, 0.5, 0.5);
        s.materials.push(m);
    }
    for (i, m) in s.geometry.tri_material.iter_mut().enumerate() {
        if !s.materials[*m as usize].is_emissive() {
            *m = first + (i % 30) as u32;
        }
    }
    for k in 0..30 {
        s.point_lights.push(PointLight {
            position: Vec3::new(100.0 + 10.0 * k as f32, 400.0, 200.0),
            intensity: Vec3::splat(1000.0),
        });
    }
    s
}

#[test]
fn every_table_reads_the_same_through_its_pages() {
    use rayflow::kernels::gpu::types::{GpuLight, GpuMaterial, GpuTriangle};
    use rayflow::pipeline::gpu::{run_probe, Probe};
    let Some(ctx) = gpu_or_skip!() else { return };
    let max = ctx.limits.max_storage_buffers_per_shader_stage;
    let mut split = [false; 5];
    let mut cwbvh_nodes_split = false;
    let scenes = [
        ("cornell", common::scene_arc("cornell"), Accel::Cwbvh),
        (
            "cornell-teapot",
            common::scene_arc("cornell-teapot"),
            Accel::Bvh2,
        ),
        (
            "cornell-teapot",
            common::scene_arc("cornell-teapot"),
            Accel::Cwbvh,
        ),
        (
            "many lights",
            Arc::new(many_lights_scene()),
            Accel::Bvh2Stackless,
        ),
    ];
    for (spec, scene, accel) in scenes {
        let v = common::variant(&[&format!("accel=\"{}\"", accel.name())]);
        let (res, _) = rayflow::cpu_session::scene_resources(scene, &v, 16, 16).unwrap();
        let tables = SceneTables::build_with(&res, accel).unwrap();
        let lens = tables.table_lens(0);
        let words = |x: &[u8]| -> Vec<[u32; 4]> { bytemuck::pod_collect_to_vec(x) };
        // Each table's elements as vec4 words, and the words per element.
        let host: [(Vec<[u32; 4]>, usize); 5] = [
            (tables.nodes.to_vec(), 1),
            (words(bytemuck::cast_slice(&tables.tris)), 3),
            (
                words(bytemuck::cast_slice::<GpuTriangle, u8>(&tables.triangles())),
                6,
            ),
            (
                words(bytemuck::cast_slice::<GpuMaterial, u8>(&tables.materials)),
                5,
            ),
            (
                words(bytemuck::cast_slice::<GpuLight, u8>(&tables.lights)),
                5,
            ),
        ];
        let mut want: Vec<u32> = host.iter().flat_map(|(w, per)| digest(w, *per)).collect();
        want.push(lens[NODES] as u32);
        // Powers of two, and 96 KiB: a page of 1024 scene triangles holds as many bytes as
        // two of 2048 layout triangles, while the node words' pages are 4096 words (64 KiB),
        // so the CWBVH's node words split before the triangles need too many pages.
        let bindings = (8..18).map(|s| 1u64 << s).chain([96 << 10]);
        for binding in bindings {
            let small = small_binding_context(binding);
            // Bindings too small for the scene's pages are refused (the render's slots take
            // 3 storage buffers, the probe's 2).
            let Ok(plan) = tables.page_plan(&small, 0) else {
                continue;
            };
            if !plan.is_paged() || plan.storage_buffers() + 2 > max {
                continue;
            }
            let set = tables.upload(&small).unwrap();
            let n = *lens.iter().max().unwrap() as u32;
            let probe = Probe {
                source: set
                    .library
                    .compose_source("digest", DIGEST, &[])
                    .unwrap()
                    .source,
                entry: "main",
                inputs: vec![bytemuck::cast_slice(&lens.map(|x| x as u32)).to_vec()],
                output_bytes: 48,
                workgroups: n.div_ceil(64),
                resources: Some((&set.layout, &set.bind_group)),
            };
            let got: Vec<u32> = bytemuck::pod_collect_to_vec(&run_probe(&small, &probe).unwrap());
            for (t, tp) in plan.tables.iter().enumerate() {
                split[t] |= tp.pages > 1;
            }
            cwbvh_nodes_split |= accel == Accel::Cwbvh && plan.tables[NODES].pages > 1;
            assert_eq!(
                &got[..11],
                &want[..],
                "{spec}, {binding} B bindings, pages {:?}: the digests (sum, xor per table; the node words' length)",
                plan.tables.map(|t| t.pages)
            );
            eprintln!(
                "{spec} ({}), {binding} B bindings: pages {:?}, every element read the same",
                accel.name(),
                plan.tables.map(|t| t.pages)
            );
        }
    }
    assert_eq!(split, [true; 5], "every table was read split into pages");
    assert!(
        cwbvh_nodes_split,
        "the CWBVH's node words were read split into pages"
    );
}

#[test]
fn the_sidecar_reports_peak_host_memory_and_the_paged_tables() {
    let Some(ctx) = gpu_or_skip!() else { return };
    let dir = std::env::temp_dir().join(format!("rayflow-gpu-pages-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_rayflow"))
        .args([
            "render",
            "stress:big:20000",
            "--backend",
            "gpu",
            "--gpu-adapter",
        ])
        .arg(&ctx.info.name)
        .args(["--gpu-max-binding", "262144", "--set", "pool.paths=64"])
        .args(["--size", "16x16", "--spp", "1", "--quiet", "-o"])
        .arg(dir.join("out.png"))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(dir.join("out.json")).unwrap();
    let j: serde_json::Value = serde_json::from_str(&text).unwrap();
    std::fs::remove_dir_all(&dir).ok();
    let host = j["peak_host_bytes"].as_u64().unwrap();
    let g = &j["gpu"];
    let (tables, buffers) = (
        g["scene_table_bytes"].as_u64().unwrap(),
        g["scene_storage_buffers"].as_u64().unwrap(),
    );
    eprintln!(
        "peak host {host} bytes, tables {tables} bytes in {buffers} storage buffers, gpu {}",
        g["gpu_bytes"]
    );
    // 19,924 triangles: 1.9 MB of scene triangles, 0.96 MB of layout triangles, the nodes.
    assert!(
        tables > 2_900_000 && buffers == 19,
        "{tables} bytes, {buffers} buffers"
    );
    assert!(g["gpu_bytes"].as_u64().unwrap() > tables);
    assert!(host > tables, "{host}");
}

#[test]
fn the_hybrid_reads_its_cache_through_the_pages_of_the_node_words() {
    use rayflow::render_cache::{build_cache, CacheBuildOptions};
    let Some(ctx) = gpu_or_skip!() else { return };
    // The cache's records and structure follow the layout's node words in their pages
    // (cache_lookup.wgsl finds them from bvh_nodes_len()).
    let small = small_binding_context(256 << 10);
    let scene = common::scene_arc("stress:big:20000");
    let v = common::variant(&["integrator=hybrid", "pool.paths=64", "seed=3"]);
    let (res, _) = rayflow::cpu_session::scene_resources(scene.clone(), &v, 24, 24).unwrap();
    let built = build_cache(&res, &scene.features(), &v, &CacheBuildOptions::default()).unwrap();
    assert!(!built.cache.records.is_empty());
    let tables = SceneTables::build(&res).unwrap();
    let words = rayflow::kernels::gpu::cache::CacheTables::build(&built.cache)
        .words_at(tables.nodes.len() as u32);
    let plan = tables.page_plan(&small, words.len()).unwrap();
    assert!(plan.tables[NODES].pages > 1, "{:?}", plan.tables);
    let o = common::spp_options(24, 24, 2);
    let render = |c: &Arc<GpuContext>| {
        let target = gpu_common::target(c, &GpuOptions::default());
        common::render_with_cache(&target, &scene, built.cache.clone(), &v, &o).report
    };
    let (whole, paged) = (render(&ctx), render(&small));
    assert_films_agree(
        &format!("hybrid, {} cache records", built.cache.records.len()),
        &whole,
        &paged,
    );
}
