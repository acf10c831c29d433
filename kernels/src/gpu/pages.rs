//! The large tables of bind group 1 in pages: each table (node words, the layout's
//! triangles, the scene's triangles, materials, lights) is split into pages that each fit
//! the adapter's storage binding, and the generated WGSL module `scene_tables` declares the
//! pages and one accessor per table (`bvh_nodes_get(i)`, `bvh_tris_get(k)`,
//! `triangles_get(i)`, `materials_get(m)`, `lights_get(k)`, and `bvh_nodes_len()`).
//!
//! The page count is a constant of the composed WGSL, which is composed per scene: a table
//! that fits one binding is declared at its usual binding and read by a one-line accessor,
//! exactly today's code, so small scenes pay nothing. A table over one binding is split into
//! pages of a power-of-two element count (the page is a shift, the index in it a mask); page
//! 0 keeps the table's binding, later pages take bindings 7, 8, ... in table order.

use rayflow_pipeline::gpu::GpuError;

/// One table of bind group 1.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TableSpec {
    /// The WGSL name of its (first page's) binding and the accessors' prefix.
    pub name: &'static str,
    /// The buffer's name in errors and labels.
    pub label: &'static str,
    /// The WGSL element type.
    pub elem: &'static str,
    pub elem_bytes: u64,
    /// Binding of page 0.
    pub binding: u32,
}

/// The tables, in binding order.
pub const TABLES: [TableSpec; 5] = [
    TableSpec {
        name: "bvh_nodes",
        label: "bvh2 nodes",
        elem: "vec4<u32>",
        elem_bytes: 16,
        binding: 2,
    },
    TableSpec {
        name: "bvh_tris",
        label: "bvh2 triangles",
        elem: "TriVerts",
        elem_bytes: 48,
        binding: 3,
    },
    TableSpec {
        name: "triangles",
        label: "triangles",
        elem: "GpuTriangle",
        elem_bytes: 96,
        binding: 4,
    },
    TableSpec {
        name: "materials",
        label: "materials",
        elem: "GpuMaterial",
        elem_bytes: std::mem::size_of::<super::types::GpuMaterial>() as u64,
        binding: 5,
    },
    TableSpec {
        name: "lights",
        label: "lights",
        elem: "GpuLight",
        elem_bytes: 80,
        binding: 6,
    },
];

/// Indices into [`TABLES`].
pub const NODES: usize = 0;
pub const TRIS: usize = 1;
pub const TRIANGLES: usize = 2;
pub const MATERIALS: usize = 3;
pub const LIGHTS: usize = 4;

/// The first binding after the scene's own seven (the uniforms and page 0 of each table).
pub const FIRST_EXTRA_BINDING: u32 = 7;

/// How one table is paged.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TablePages {
    /// Elements in the table (at least 1: an empty table is bound as one element).
    pub len: u64,
    /// Elements per page: `len` for one page, else a power of two.
    pub page_elems: u64,
    pub pages: u32,
}

impl TablePages {
    /// Elements of page `k`.
    pub fn range(&self, k: u32) -> std::ops::Range<u64> {
        let lo = k as u64 * self.page_elems;
        lo..(lo + self.page_elems).min(self.len)
    }

    fn shift(&self) -> u32 {
        self.page_elems.trailing_zeros()
    }
}

/// The pages of every table, and the WGSL that reads them.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PagePlan {
    pub tables: [TablePages; 5],
    /// The largest page the plan was made for (bytes).
    pub page_bytes: u64,
}

impl PagePlan {
    /// Every table in one page of `lens[t]` elements (the library outside a render).
    pub fn single(lens: [u64; 5]) -> PagePlan {
        PagePlan {
            tables: lens.map(|n| {
                let len = n.max(1);
                TablePages {
                    len,
                    page_elems: len,
                    pages: 1,
                }
            }),
            page_bytes: u64::MAX,
        }
    }

    /// Tables of `lens[t]` elements in pages of at most `page_bytes` (the adapter's
    /// `max_storage_buffer_binding_size`, or `max_buffer_size` where that is smaller). An
    /// error when an element does not fit a page, or a table needs more than 2^32 elements.
    pub fn new(lens: [u64; 5], page_bytes: u64) -> Result<PagePlan, GpuError> {
        let mut tables = PagePlan::single(lens).tables;
        for (t, spec) in tables.iter_mut().zip(&TABLES) {
            if t.len > u32::MAX as u64 {
                return Err(GpuError::SceneTooLarge(format!(
                    "table '{}' has {} elements; the GPU kernels index at most 2^32",
                    spec.label, t.len
                )));
            }
            if t.len * spec.elem_bytes <= page_bytes {
                continue;
            }
            let fit = page_bytes / spec.elem_bytes;
            if fit == 0 {
                return Err(GpuError::TooLarge {
                    name: format!("one element of '{}'", spec.label),
                    size: spec.elem_bytes,
                    limit: "max_storage_buffer_binding_size",
                    max: page_bytes,
                });
            }
            let page_elems = 1u64 << (63 - fit.leading_zeros());
            t.page_elems = page_elems;
            t.pages = t.len.div_ceil(page_elems) as u32;
        }
        Ok(PagePlan { tables, page_bytes })
    }

    /// Storage buffers the tables bind.
    pub fn storage_buffers(&self) -> u32 {
        self.tables.iter().map(|t| t.pages).sum()
    }

    /// Whether any table is split.
    pub fn is_paged(&self) -> bool {
        self.tables.iter().any(|t| t.pages > 1)
    }

    /// Bytes of every table on the GPU.
    pub fn bytes(&self) -> u64 {
        self.tables
            .iter()
            .zip(&TABLES)
            .map(|(t, s)| t.len * s.elem_bytes)
            .sum()
    }

    /// (table, page, binding) of every page, in binding order.
    pub fn bindings(&self) -> Vec<(usize, u32, u32)> {
        let mut v: Vec<(usize, u32, u32)> = (0..TABLES.len())
            .map(|t| (t, 0, TABLES[t].binding))
            .collect();
        let mut next = FIRST_EXTRA_BINDING;
        for (t, tp) in self.tables.iter().enumerate() {
            for k in 1..tp.pages {
                v.push((t, k, next));
                next += 1;
            }
        }
        v
    }

    /// The generated `scene_tables` module: the tables' bindings and accessors.
    pub fn wgsl(&self) -> String {
        let mut s = String::from(
            "// scene_tables: the scene's tables in bind group 1 and their accessors \
             (generated by kernels/src/gpu/pages.rs)\n",
        );
        let bindings = self.bindings();
        for (t, (spec, tp)) in TABLES.iter().zip(&self.tables).enumerate() {
            let (name, elem) = (spec.name, spec.elem);
            if tp.pages == 1 {
                s += &format!(
                    "@group(1) @binding({b}) var<storage, read> {name}: array<{elem}>;\n\
                     fn {name}_get(i: u32) -> {elem} {{ return {name}[i]; }}\n",
                    b = spec.binding
                );
                if t == NODES {
                    s += &format!("fn {name}_len() -> u32 {{ return arrayLength(&{name}); }}\n");
                }
                continue;
            }
            for &(_, k, b) in bindings.iter().filter(|(bt, _, _)| *bt == t) {
                s += &format!(
                    "@group(1) @binding({b}) var<storage, read> {name}_p{k}: array<{elem}>;\n"
                );
            }
            let shift = tp.shift();
            s += &format!(
                "// {name}: {len} elements in {pages} pages of {pe}\n\
                 fn {name}_get(i: u32) -> {elem} {{\n    let o = i & {mask}u;\n    var r: {elem};\n    switch i >> {shift}u {{\n",
                len = tp.len,
                pages = tp.pages,
                pe = tp.page_elems,
                mask = tp.page_elems - 1,
            );
            for k in 0..tp.pages {
                let case = if k + 1 == tp.pages {
                    "default".to_string()
                } else {
                    format!("case {k}u")
                };
                s += &format!("        {case}: {{ r = {name}_p{k}[o]; }}\n");
            }
            s += "    }\n    return r;\n}\n";
            if t == NODES {
                s += &format!("fn {name}_len() -> u32 {{ return {}u; }}\n", tp.len);
            }
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_table_over_a_page_splits_in_power_of_two_pages_and_binds_after_the_seven() {
        // 100 triangles of 48 bytes in 1 KiB pages: 16 per page, 7 pages.
        let p = PagePlan::new([10, 100, 5, 1, 0], 1024).unwrap();
        assert_eq!(p.tables[NODES].pages, 1);
        let t = p.tables[TRIS];
        assert_eq!((t.page_elems, t.pages), (16, 7));
        assert_eq!(t.range(6), 96..100);
        // 5 scene triangles of 96 bytes (480) fit one page.
        assert_eq!(p.tables[TRIANGLES].pages, 1);
        assert_eq!(p.tables[LIGHTS].len, 1, "an empty table binds one element");
        assert_eq!(p.storage_buffers(), 5 + 6);
        let b = p.bindings();
        assert_eq!(
            &b[..5],
            &[(0, 0, 2), (1, 0, 3), (2, 0, 4), (3, 0, 5), (4, 0, 6)]
        );
        assert_eq!(b[5], (TRIS, 1, 7));
        assert_eq!(b[10], (TRIS, 6, 12));
        let w = p.wgsl();
        assert!(w.contains("var<storage, read> bvh_tris_p6: array<TriVerts>"));
        assert!(w.contains("switch i >> 4u"));
        assert!(w.contains("fn bvh_nodes_get(i: u32) -> vec4<u32> { return bvh_nodes[i]; }"));
    }

    #[test]
    fn one_page_is_the_plain_binding() {
        let p = PagePlan::new([10, 100, 5, 1, 3], 1 << 20).unwrap();
        assert!(!p.is_paged());
        assert_eq!(
            p,
            PagePlan {
                page_bytes: 1 << 20,
                ..PagePlan::single([10, 100, 5, 1, 3])
            }
        );
        let w = p.wgsl();
        assert!(!w.contains("switch"));
        assert!(
            w.contains("@group(1) @binding(4) var<storage, read> triangles: array<GpuTriangle>;")
        );
        assert!(w.contains("return arrayLength(&bvh_nodes)"));
    }

    #[test]
    fn an_element_larger_than_a_page_is_an_error() {
        let e = PagePlan::new([1, 1, 1, 1, 1], 32).unwrap_err().to_string();
        assert!(e.contains("one element of 'bvh2 triangles'"), "{e}");
    }
}
