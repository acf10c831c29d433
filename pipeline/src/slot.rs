//! Slot declarations: the SoA streams that flow between stages.
//!
//! A slot is declared once, with its columns and element types; both executors allocate
//! it from that declaration (a `Vec` per column on the CPU, a buffer range on the GPU).

use bytemuck::Pod;
use glam::{UVec4, Vec2, Vec4};

/// Element type of one column. Mirrors the WGSL scalar/vector type it is bound as.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ElemType {
    F32,
    U32,
    I32,
    Vec2F32,
    Vec4F32,
    Vec4U32,
}

impl ElemType {
    pub const fn size(self) -> usize {
        match self {
            ElemType::F32 | ElemType::U32 | ElemType::I32 => 4,
            ElemType::Vec2F32 => 8,
            ElemType::Vec4F32 | ElemType::Vec4U32 => 16,
        }
    }

    /// The WGSL type a GPU kernel declares for this column's array element.
    pub const fn wgsl(self) -> &'static str {
        match self {
            ElemType::F32 => "f32",
            ElemType::U32 => "u32",
            ElemType::I32 => "i32",
            ElemType::Vec2F32 => "vec2<f32>",
            ElemType::Vec4F32 => "vec4<f32>",
            ElemType::Vec4U32 => "vec4<u32>",
        }
    }
}

/// A Rust type that can live in a column; ties the type to its [`ElemType`] so that a
/// kernel asking for the wrong type is caught, not reinterpreted.
pub trait Elem: Pod + Send + Sync {
    const TYPE: ElemType;
}
impl Elem for f32 {
    const TYPE: ElemType = ElemType::F32;
}
impl Elem for u32 {
    const TYPE: ElemType = ElemType::U32;
}
impl Elem for i32 {
    const TYPE: ElemType = ElemType::I32;
}
impl Elem for Vec2 {
    const TYPE: ElemType = ElemType::Vec2F32;
}
impl Elem for Vec4 {
    const TYPE: ElemType = ElemType::Vec4F32;
}
impl Elem for UVec4 {
    const TYPE: ElemType = ElemType::Vec4U32;
}

/// How many elements a slot holds, resolved against the executor's sizes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Capacity {
    /// One element per path in the pool (the wavefront's working set).
    PathPool,
    /// `n` elements per path, where `n` is a named per-path multiplicity (e.g. shadow rays).
    PerPath(&'static str),
    /// One element per film pixel.
    Pixels,
    /// A fixed element count.
    Fixed(usize),
}

/// Streams carry per-element data; queues are index lists with a length counter
/// (pbrt-v4's SoA work queues with an atomic length).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SlotKind {
    Stream,
    Queue,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ColumnDecl {
    pub name: &'static str,
    pub ty: ElemType,
}

pub const fn col(name: &'static str, ty: ElemType) -> ColumnDecl {
    ColumnDecl { name, ty }
}

#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SlotDecl {
    pub name: &'static str,
    pub kind: SlotKind,
    pub capacity: Capacity,
    pub columns: Vec<ColumnDecl>,
}

impl SlotDecl {
    pub fn stream(name: &'static str, capacity: Capacity, columns: &[ColumnDecl]) -> Self {
        SlotDecl {
            name,
            kind: SlotKind::Stream,
            capacity,
            columns: columns.to_vec(),
        }
    }

    /// A queue is a single `items: u32` column plus a length counter.
    pub fn queue(name: &'static str, capacity: Capacity) -> Self {
        SlotDecl {
            name,
            kind: SlotKind::Queue,
            capacity,
            columns: vec![col(QUEUE_ITEMS, ElemType::U32)],
        }
    }

    pub fn column(&self, name: &str) -> Option<&ColumnDecl> {
        self.columns.iter().find(|c| c.name == name)
    }

    /// Bytes per element over all columns.
    pub fn stride(&self) -> usize {
        self.columns.iter().map(|c| c.ty.size()).sum()
    }
}

/// Column name of a queue's index list.
pub const QUEUE_ITEMS: &str = "items";

/// A stage's use of one column: which slot, which column, and the type it expects.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct SlotUse {
    pub slot: &'static str,
    pub column: &'static str,
    pub ty: ElemType,
}

pub const fn uses(slot: &'static str, column: &'static str, ty: ElemType) -> SlotUse {
    SlotUse { slot, column, ty }
}

impl std::fmt::Display for SlotUse {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}.{}", self.slot, self.column)
    }
}

/// Sizes the executor resolves capacities against.
#[derive(Clone, Debug, Default)]
pub struct Sizes {
    pub path_pool: usize,
    pub pixels: usize,
    pub per_path: Vec<(&'static str, usize)>,
}

impl Sizes {
    pub fn resolve(&self, c: Capacity) -> usize {
        match c {
            Capacity::PathPool => self.path_pool,
            Capacity::Pixels => self.pixels,
            Capacity::Fixed(n) => n,
            Capacity::PerPath(name) => {
                let n = self
                    .per_path
                    .iter()
                    .find(|(k, _)| *k == name)
                    .map(|(_, n)| *n)
                    .unwrap_or(1);
                self.path_pool * n
            }
        }
    }
}
