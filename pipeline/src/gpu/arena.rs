//! Slot columns on the GPU, packed into few bindings: every 4- and 8-byte column (f32, u32,
//! i32, vec2<f32>) lives in a word arena `array<u32>`, every 16-byte column in a vec4 arena
//! `array<vec4<u32>>`, each column an offset range (16-byte aligned). An arena that would
//! outgrow the adapter's `max_storage_buffer_binding_size` is continued in a new binding.
//!
//! Queues: the `items` column of a queue has two sides (ping-pong): stages read the *in*
//! side and append to the *out* side with an atomic counter; a one-thread `flip` kernel
//! after the writing stage swaps the sides, moves the count and writes the indirect
//! dispatch arguments of the stages that run over the queue. The counters buffer holds, per
//! queue, `[in_len, out_len, parity, overflow]`, then one word per named statistic.
//!
//! [`ArenaLayout::stage_wgsl`] generates, for one stage, the bindings and accessor functions
//! of exactly the columns it declares: `slot_col(i)` for reads, `set_slot_col(i, v)` for
//! writes, `q_len()`, `q_item(i)`, `q_push(v)` for queues, `count_add(CNT_NAME, n)` for
//! statistics. A kernel touching an undeclared column does not compile.

use std::fmt::Write as _;

use crate::slot::{ElemType, Sizes, SlotDecl, SlotKind, SlotUse, QUEUE_ITEMS};

use super::error::GpuError;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ArenaKind {
    /// `array<u32>`: 4- and 8-byte elements.
    Words,
    /// `array<vec4<u32>>`: 16-byte elements.
    Vec4,
}

impl ArenaKind {
    fn of(ty: ElemType) -> ArenaKind {
        if ty.size() == 16 {
            ArenaKind::Vec4
        } else {
            ArenaKind::Words
        }
    }
}

#[derive(Clone, Debug)]
pub struct Arena {
    pub kind: ArenaKind,
    /// WGSL name of the binding.
    pub name: String,
    pub bytes: u64,
}

#[derive(Clone, Debug)]
pub struct ColumnLoc {
    pub slot: &'static str,
    pub column: &'static str,
    pub ty: ElemType,
    pub arena: usize,
    /// Start in the arena's units: words (Words) or vec4s (Vec4).
    pub base: u64,
    /// Elements per side.
    pub len: u64,
    /// 2 for a queue's items (ping-pong), else 1.
    pub sides: u64,
}

impl ColumnLoc {
    /// Byte offset of element `i` of side `side` in its arena buffer.
    pub fn byte_offset(&self, side: u64, i: u64) -> u64 {
        let unit = match ArenaKind::of(self.ty) {
            ArenaKind::Words => 4,
            ArenaKind::Vec4 => 16,
        };
        let per = self.ty.size() as u64;
        self.base * unit + (side * self.len + i) * per
    }
}

#[derive(Clone, Debug)]
pub struct QueueLoc {
    pub name: &'static str,
    pub capacity: u64,
    /// First of its four words in the counters buffer.
    pub counter: u32,
}

/// Words per queue in the counters buffer: in_len, out_len, parity, overflow,
/// nonempty_flips.
pub const QUEUE_WORDS: u32 = 5;
/// Offset of `nonempty_flips` among a queue's words.
pub const QUEUE_NONEMPTY_FLIPS: u32 = 4;

#[derive(Clone, Debug)]
pub struct ArenaLayout {
    pub arenas: Vec<Arena>,
    pub columns: Vec<ColumnLoc>,
    pub queues: Vec<QueueLoc>,
    /// Named statistics, in counter order after the queues.
    pub stats: Vec<&'static str>,
}

/// WGSL identifier for a slot/column name.
pub fn ident(s: &str) -> String {
    s.chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
        .collect()
}

pub fn upper(s: &str) -> String {
    ident(s).to_ascii_uppercase()
}

impl ArenaLayout {
    pub fn new(
        decls: &[SlotDecl],
        sizes: &Sizes,
        stats: &[&'static str],
        max_binding: u64,
    ) -> Result<ArenaLayout, GpuError> {
        let mut arenas: Vec<Arena> = Vec::new();
        let mut columns = Vec::new();
        let mut queues = Vec::new();
        for d in decls {
            let n = sizes.resolve(d.capacity) as u64;
            if d.kind == SlotKind::Queue {
                queues.push(QueueLoc {
                    name: d.name,
                    capacity: n,
                    counter: queues.len() as u32 * QUEUE_WORDS,
                });
            }
            for c in &d.columns {
                let sides = if d.kind == SlotKind::Queue && c.name == QUEUE_ITEMS {
                    2
                } else {
                    1
                };
                let kind = ArenaKind::of(c.ty);
                let bytes = (n.max(1) * sides * c.ty.size() as u64).next_multiple_of(16);
                if bytes > max_binding {
                    return Err(GpuError::TooLarge {
                        name: format!("column {}.{} ({} elements)", d.name, c.name, n * sides),
                        size: bytes,
                        limit: "max_storage_buffer_binding_size",
                        max: max_binding,
                    });
                }
                let a = match arenas
                    .iter()
                    .rposition(|a| a.kind == kind && a.bytes + bytes <= max_binding)
                {
                    Some(a) => a,
                    None => {
                        let k = arenas.iter().filter(|a| a.kind == kind).count();
                        let name = match kind {
                            ArenaKind::Words => format!("arena_w{k}"),
                            ArenaKind::Vec4 => format!("arena_v{k}"),
                        };
                        arenas.push(Arena {
                            kind,
                            name,
                            bytes: 0,
                        });
                        arenas.len() - 1
                    }
                };
                let unit = if kind == ArenaKind::Words { 4 } else { 16 };
                let base = arenas[a].bytes / unit;
                arenas[a].bytes += bytes;
                columns.push(ColumnLoc {
                    slot: d.name,
                    column: c.name,
                    ty: c.ty,
                    arena: a,
                    base,
                    len: n,
                    sides,
                });
            }
        }
        for a in &mut arenas {
            a.bytes = a.bytes.max(16);
        }
        Ok(ArenaLayout {
            arenas,
            columns,
            queues,
            stats: stats.to_vec(),
        })
    }

    pub fn column(&self, slot: &str, column: &str) -> Option<&ColumnLoc> {
        self.columns
            .iter()
            .find(|c| c.slot == slot && c.column == column)
    }

    pub fn queue(&self, name: &str) -> Option<&QueueLoc> {
        self.queues.iter().find(|q| q.name == name)
    }

    pub fn stat_index(&self, name: &str) -> Option<u32> {
        self.stats
            .iter()
            .position(|s| *s == name)
            .map(|i| self.stats_base() + i as u32)
    }

    pub fn stats_base(&self) -> u32 {
        self.queues.len() as u32 * QUEUE_WORDS
    }

    pub fn counter_words(&self) -> u32 {
        self.stats_base() + self.stats.len() as u32
    }

    pub fn bytes(&self) -> u64 {
        self.arenas.iter().map(|a| a.bytes).sum()
    }

    /// Bindings of group 0: arenas `0..A`, counters `A`, batch uniform `A + 1`.
    pub fn counters_binding(&self) -> u32 {
        self.arenas.len() as u32
    }

    pub fn batch_binding(&self) -> u32 {
        self.arenas.len() as u32 + 1
    }

    /// Bindings, accessors and queue/statistics helpers for a stage that reads `reads` and
    /// writes `writes`.
    pub fn stage_wgsl(&self, reads: &[SlotUse], writes: &[SlotUse]) -> Result<String, GpuError> {
        let mut s = String::new();
        let _ = writeln!(
            s,
            "// ---- generated by rayflow-pipeline: slot bindings and accessors ----"
        );
        for (i, a) in self.arenas.iter().enumerate() {
            let ty = match a.kind {
                ArenaKind::Words => "array<u32>",
                ArenaKind::Vec4 => "array<vec4<u32>>",
            };
            let _ = writeln!(
                s,
                "@group(0) @binding({i}) var<storage, read_write> {}: {ty};",
                a.name
            );
        }
        let _ = writeln!(
            s,
            "@group(0) @binding({}) var<storage, read_write> counters: array<atomic<u32>>;",
            self.counters_binding()
        );
        let _ = writeln!(s, "struct BatchParams {{ words: array<vec4<u32>, 4> }}");
        let _ = writeln!(
            s,
            "@group(0) @binding({}) var<uniform> batch: BatchParams;",
            self.batch_binding()
        );
        let _ = writeln!(
            s,
            "fn batch_word(k: u32) -> u32 {{ return batch.words[k >> 2u][k & 3u]; }}"
        );
        // Statistics.
        let _ = writeln!(s, "const NUM_STATS: u32 = {}u;", self.stats.len().max(1));
        let _ = writeln!(s, "const STATS_BASE: u32 = {}u;", self.stats_base());
        for (i, st) in self.stats.iter().enumerate() {
            let _ = writeln!(s, "const CNT_{}: u32 = {i}u;", upper(st));
        }
        let _ = writeln!(s, "var<workgroup> wg_stats: array<atomic<u32>, NUM_STATS>;");
        let _ = writeln!(
            s,
            "fn count_add(c: u32, n: u32) {{ if n != 0u {{ atomicAdd(&wg_stats[c], n); }} }}"
        );

        let mut seen: Vec<(&str, &str)> = Vec::new();
        let mut set_seen: Vec<(&str, &str)> = Vec::new();
        let mut queue_used: Vec<&str> = Vec::new();
        let mut queue_fns: Vec<(&str, bool)> = Vec::new();
        for (u, write) in reads
            .iter()
            .map(|u| (u, false))
            .chain(writes.iter().map(|u| (u, true)))
        {
            let c = self.column(u.slot, u.column).ok_or_else(|| {
                GpuError::Slot(format!("no column {}.{} is allocated", u.slot, u.column))
            })?;
            if c.ty != u.ty {
                return Err(GpuError::Slot(format!(
                    "column {}.{} is {:?}, used as {:?}",
                    u.slot, u.column, c.ty, u.ty
                )));
            }
            if let Some(q) = self.queue(u.slot).filter(|_| u.column == QUEUE_ITEMS) {
                if !queue_used.contains(&q.name) {
                    queue_used.push(q.name);
                    self.queue_common(&mut s, q, c);
                }
                if !queue_fns.contains(&(q.name, write)) {
                    queue_fns.push((q.name, write));
                    if write {
                        self.queue_push(&mut s, q, c);
                    } else {
                        self.queue_read(&mut s, q, c);
                    }
                }
                continue;
            }
            let first = !seen.contains(&(u.slot, u.column));
            if first {
                seen.push((u.slot, u.column));
                self.getter(&mut s, c);
            }
            if write && !set_seen.contains(&(u.slot, u.column)) {
                set_seen.push((u.slot, u.column));
                self.setter(&mut s, c);
            }
        }
        let _ = writeln!(s, "// ---- end of generated accessors ----");
        Ok(s)
    }

    /// Names of queues a stage touches (for the parity load in the entry wrapper).
    pub fn queues_used(&self, uses: &[SlotUse]) -> Vec<&QueueLoc> {
        let mut v: Vec<&QueueLoc> = Vec::new();
        for u in uses {
            if u.column != QUEUE_ITEMS {
                continue;
            }
            if let Some(q) = self.queue(u.slot) {
                if !v.iter().any(|x| x.name == q.name) {
                    v.push(q);
                }
            }
        }
        v
    }

    fn arena_name(&self, c: &ColumnLoc) -> &str {
        &self.arenas[c.arena].name
    }

    fn getter(&self, s: &mut String, c: &ColumnLoc) {
        let name = format!("{}_{}", ident(c.slot), ident(c.column));
        let base = format!("{}_BASE", name.to_ascii_uppercase());
        let a = self.arena_name(c);
        let _ = writeln!(s, "const {base}: u32 = {}u;", c.base);
        let _ = match c.ty {
            ElemType::F32 => writeln!(s, "fn {name}(i: u32) -> f32 {{ return bitcast<f32>({a}[{base} + i]); }}"),
            ElemType::U32 => writeln!(s, "fn {name}(i: u32) -> u32 {{ return {a}[{base} + i]; }}"),
            ElemType::I32 => writeln!(s, "fn {name}(i: u32) -> i32 {{ return bitcast<i32>({a}[{base} + i]); }}"),
            ElemType::Vec2F32 => writeln!(
                s,
                "fn {name}(i: u32) -> vec2<f32> {{ let w = {base} + 2u * i; return bitcast<vec2<f32>>(vec2<u32>({a}[w], {a}[w + 1u])); }}"
            ),
            ElemType::Vec4F32 => writeln!(s, "fn {name}(i: u32) -> vec4<f32> {{ return bitcast<vec4<f32>>({a}[{base} + i]); }}"),
            ElemType::Vec4U32 => writeln!(s, "fn {name}(i: u32) -> vec4<u32> {{ return {a}[{base} + i]; }}"),
        };
    }

    fn setter(&self, s: &mut String, c: &ColumnLoc) {
        let name = format!("{}_{}", ident(c.slot), ident(c.column));
        let base = format!("{}_BASE", name.to_ascii_uppercase());
        let a = self.arena_name(c);
        let _ = match c.ty {
            ElemType::F32 => writeln!(s, "fn set_{name}(i: u32, v: f32) {{ {a}[{base} + i] = bitcast<u32>(v); }}"),
            ElemType::U32 => writeln!(s, "fn set_{name}(i: u32, v: u32) {{ {a}[{base} + i] = v; }}"),
            ElemType::I32 => writeln!(s, "fn set_{name}(i: u32, v: i32) {{ {a}[{base} + i] = bitcast<u32>(v); }}"),
            ElemType::Vec2F32 => writeln!(
                s,
                "fn set_{name}(i: u32, v: vec2<f32>) {{ let w = {base} + 2u * i; let b = bitcast<vec2<u32>>(v); {a}[w] = b.x; {a}[w + 1u] = b.y; }}"
            ),
            ElemType::Vec4F32 => writeln!(s, "fn set_{name}(i: u32, v: vec4<f32>) {{ {a}[{base} + i] = bitcast<vec4<u32>>(v); }}"),
            ElemType::Vec4U32 => writeln!(s, "fn set_{name}(i: u32, v: vec4<u32>) {{ {a}[{base} + i] = v; }}"),
        };
    }

    fn queue_common(&self, s: &mut String, q: &QueueLoc, c: &ColumnLoc) {
        let n = ident(q.name);
        let up = upper(q.name);
        let _ = writeln!(s, "const Q_{up}: u32 = {}u;", q.counter);
        let _ = writeln!(s, "const {up}_CAPACITY: u32 = {}u;", q.capacity);
        let _ = writeln!(s, "const {up}_ITEMS_BASE: u32 = {}u;", c.base);
        let _ = writeln!(s, "var<private> {n}_parity: u32;");
        let _ = writeln!(
            s,
            "fn {n}_len() -> u32 {{ return atomicLoad(&counters[Q_{up}]); }}"
        );
    }

    fn queue_read(&self, s: &mut String, q: &QueueLoc, c: &ColumnLoc) {
        let n = ident(q.name);
        let up = upper(q.name);
        let a = self.arena_name(c);
        let _ = writeln!(s, "fn {n}_item(i: u32) -> u32 {{ return {a}[{up}_ITEMS_BASE + {n}_parity * {up}_CAPACITY + i]; }}");
    }

    fn queue_push(&self, s: &mut String, q: &QueueLoc, c: &ColumnLoc) {
        let n = ident(q.name);
        let up = upper(q.name);
        let a = self.arena_name(c);
        let _ = writeln!(
            s,
            "fn {n}_push(v: u32) {{ let k = atomicAdd(&counters[Q_{up} + 1u], 1u); if k < {up}_CAPACITY {{ {a}[{up}_ITEMS_BASE + (1u - {n}_parity) * {up}_CAPACITY + k] = v; }} }}"
        );
    }

    /// The flip kernel of queue `q`: out side becomes in side, and the indirect arguments
    /// `(ceil(n / wg), 1, 1)` (capped at `max_groups`) are written for each `(slot, wg)`.
    pub fn flip_wgsl(
        &self,
        q: &QueueLoc,
        dispatch: &[(u32, u32, u32)],
        work_counters: &[u32],
        count_nonempty: bool,
    ) -> String {
        let mut s = String::new();
        let _ = writeln!(
            s,
            "@group(0) @binding(0) var<storage, read_write> counters: array<atomic<u32>>;"
        );
        let _ = writeln!(
            s,
            "@group(0) @binding(1) var<storage, read_write> indirect: array<u32>;"
        );
        let _ = writeln!(s, "@compute @workgroup_size(1)");
        let _ = writeln!(s, "fn flip() {{");
        let _ = writeln!(s, "    let q = {}u;", q.counter);
        let _ = writeln!(s, "    let n = atomicLoad(&counters[q + 1u]);");
        let _ = writeln!(
            s,
            "    if n > {}u {{ atomicMax(&counters[q + 3u], n); }}",
            q.capacity
        );
        let _ = writeln!(s, "    let m = min(n, {}u);", q.capacity);
        let _ = writeln!(s, "    atomicStore(&counters[q], m);");
        if count_nonempty {
            let _ = writeln!(
                s,
                "    if m > 0u {{ atomicAdd(&counters[q + {QUEUE_NONEMPTY_FLIPS}u], 1u); }}"
            );
        }
        let _ = writeln!(s, "    atomicStore(&counters[q + 1u], 0u);");
        let _ = writeln!(
            s,
            "    atomicStore(&counters[q + 2u], 1u - atomicLoad(&counters[q + 2u]));"
        );
        for c in work_counters {
            let _ = writeln!(s, "    atomicStore(&counters[{c}u], 0u);");
        }
        for &(slot, wg, maxg) in dispatch {
            let _ = writeln!(
                s,
                "    indirect[{}u] = min((m + {}u) / {wg}u, {maxg}u);",
                slot * 3,
                wg - 1
            );
            let _ = writeln!(s, "    indirect[{}u] = 1u;", slot * 3 + 1);
            let _ = writeln!(s, "    indirect[{}u] = 1u;", slot * 3 + 2);
        }
        let _ = writeln!(s, "}}");
        s
    }
}

/// How a stage's threads are given its items.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Distribution {
    /// One thread per item (a grid-stride loop only when the queue outgrows the dispatch).
    Plain,
    /// Persistent threads, a static contiguous share of the items per workgroup (the paper).
    PersistentStatic,
    /// Persistent threads fetching batches of `batch` items from the atomic work counter
    /// `counter` of the counters buffer (Aila & Laine); the counter is zeroed before each
    /// dispatch by the flip of the domain queue.
    PersistentAtomic { counter: u32, batch: u32 },
}

/// The entry point wrapping a stage's `fn ENTRY(i: u32)`: the distribution's loop over the
/// domain queue's length, queue parities loaded once per thread, statistics summed per
/// workgroup and added to the counters once.
pub fn entry_wgsl(
    entry: &str,
    domain: &str,
    wg: u32,
    queues: &[&QueueLoc],
    dist: Distribution,
) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "// ---- generated entry point ({dist:?}) ----");
    let _ = writeln!(s, "var<workgroup> wg_len: u32;");
    if let Distribution::PersistentAtomic { .. } = dist {
        let _ = writeln!(s, "var<workgroup> wg_next: u32;");
    }
    let _ = writeln!(s, "@compute @workgroup_size({wg})");
    let _ = writeln!(
        s,
        "fn rayflow_main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(local_invocation_index) lid: u32, @builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {{"
    );
    let _ = writeln!(
        s,
        "    for (var c = lid; c < NUM_STATS; c += {wg}u) {{ atomicStore(&wg_stats[c], 0u); }}"
    );
    for q in queues {
        let _ = writeln!(
            s,
            "    {}_parity = atomicLoad(&counters[Q_{} + 2u]);",
            ident(q.name),
            upper(q.name)
        );
    }
    let _ = writeln!(
        s,
        "    if lid == 0u {{ wg_len = {}_len(); }}",
        ident(domain)
    );
    let _ = writeln!(s, "    let n = workgroupUniformLoad(&wg_len);");
    match dist {
        Distribution::Plain => {
            let _ = writeln!(s, "    let stride = nwg.x * {wg}u;");
            let _ = writeln!(
                s,
                "    for (var i = gid.x; i < n; i += stride) {{ {entry}(i); }}"
            );
        }
        Distribution::PersistentStatic => {
            // Workgroup w owns items [w * share, (w + 1) * share), share a multiple of wg.
            let _ = writeln!(
                s,
                "    let share = ((n + nwg.x * {wg}u - 1u) / (nwg.x * {wg}u)) * {wg}u;"
            );
            let _ = writeln!(s, "    let start = wid.x * share;");
            let _ = writeln!(s, "    let end = min(start + share, n);");
            let _ = writeln!(
                s,
                "    for (var i = start + lid; i < end; i += {wg}u) {{ {entry}(i); }}"
            );
        }
        Distribution::PersistentAtomic { counter, batch } => {
            let _ = writeln!(s, "    loop {{");
            let _ = writeln!(
                s,
                "        if lid == 0u {{ wg_next = atomicAdd(&counters[{counter}u], {batch}u); }}"
            );
            let _ = writeln!(s, "        let base = workgroupUniformLoad(&wg_next);");
            let _ = writeln!(s, "        if base >= n {{ break; }}");
            let _ = writeln!(s, "        let end = min(base + {batch}u, n);");
            let _ = writeln!(
                s,
                "        for (var i = base + lid; i < end; i += {wg}u) {{ {entry}(i); }}"
            );
            let _ = writeln!(s, "    }}");
        }
    }
    let _ = writeln!(s, "    workgroupBarrier();");
    let _ = writeln!(s, "    for (var c = lid; c < NUM_STATS; c += {wg}u) {{");
    let _ = writeln!(s, "        let v = atomicLoad(&wg_stats[c]);");
    let _ = writeln!(
        s,
        "        if v != 0u {{ atomicAdd(&counters[STATS_BASE + c], v); }}"
    );
    let _ = writeln!(s, "    }}");
    let _ = writeln!(s, "}}");
    s
}
