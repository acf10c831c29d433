//! CPU storage of slots: one aligned `Vec` per column, borrowed per stage.
//!
//! Columns sit in `RefCell`s so a stage can hold its read columns shared and its write
//! columns exclusive at the same time; the access check ensures a stage touches only the
//! columns it declared, so the graph's edges are the truth about data flow.

use std::cell::{Ref, RefCell, RefMut};
use std::collections::HashMap;
use std::sync::atomic::{AtomicU64, Ordering};

use glam::Vec4;

use crate::slot::{Elem, Sizes, SlotDecl, SlotKind, SlotUse, QUEUE_ITEMS};
use crate::PipelineError;

struct Column {
    ty: crate::slot::ElemType,
    len: usize,
    // Vec4 backing gives 16-byte alignment for every element type.
    data: RefCell<Vec<Vec4>>,
}

impl Column {
    fn new(ty: crate::slot::ElemType, len: usize) -> Self {
        let words = (len * ty.size()).div_ceil(16);
        Column {
            ty,
            len,
            data: RefCell::new(vec![Vec4::ZERO; words]),
        }
    }
}

/// All slot columns of one executor, plus queue lengths and counters.
pub struct SlotStore {
    decls: Vec<SlotDecl>,
    columns: HashMap<(&'static str, &'static str), Column>,
    queue_len: HashMap<&'static str, RefCell<usize>>,
    counters: HashMap<&'static str, AtomicU64>,
}

impl SlotStore {
    pub fn new(decls: &[SlotDecl], sizes: &Sizes) -> Self {
        let mut columns = HashMap::new();
        let mut queue_len = HashMap::new();
        for d in decls {
            let n = sizes.resolve(d.capacity);
            for c in &d.columns {
                columns.insert((d.name, c.name), Column::new(c.ty, n));
            }
            if d.kind == SlotKind::Queue {
                queue_len.insert(d.name, RefCell::new(0));
            }
        }
        SlotStore {
            decls: decls.to_vec(),
            columns,
            queue_len,
            counters: HashMap::new(),
        }
    }

    pub fn decls(&self) -> &[SlotDecl] {
        &self.decls
    }

    /// Bytes held by all columns (the path pool, shadow rays, film, ...).
    pub fn bytes(&self) -> usize {
        self.columns.values().map(|c| c.len * c.ty.size()).sum()
    }

    fn column<T: Elem>(&self, slot: &str, column: &str) -> Result<&Column, PipelineError> {
        let key = self
            .columns
            .keys()
            .find(|(s, c)| *s == slot && *c == column)
            .ok_or_else(|| {
                PipelineError::Slot(format!("no column {slot}.{column} is allocated"))
            })?;
        let col = &self.columns[key];
        if col.ty != T::TYPE {
            return Err(PipelineError::Slot(format!(
                "column {slot}.{column} is {:?}, accessed as {:?}",
                col.ty,
                T::TYPE
            )));
        }
        Ok(col)
    }

    /// Unchecked (by stage declarations) shared access: for drivers and tests.
    pub fn get<T: Elem>(&self, slot: &str, column: &str) -> Result<Ref<'_, [T]>, PipelineError> {
        let col = self.column::<T>(slot, column)?;
        let b = col
            .data
            .try_borrow()
            .map_err(|_| PipelineError::Slot(format!("column {slot}.{column} is being written")))?;
        let len = col.len;
        Ok(Ref::map(b, |v| &bytemuck::cast_slice::<Vec4, T>(v)[..len]))
    }

    /// Unchecked exclusive access: for drivers (filling the work slot) and tests.
    pub fn get_mut<T: Elem>(
        &self,
        slot: &str,
        column: &str,
    ) -> Result<RefMut<'_, [T]>, PipelineError> {
        let col = self.column::<T>(slot, column)?;
        let b = col.data.try_borrow_mut().map_err(|_| {
            PipelineError::Slot(format!("column {slot}.{column} is already borrowed"))
        })?;
        let len = col.len;
        Ok(RefMut::map(b, |v| {
            &mut bytemuck::cast_slice_mut::<Vec4, T>(v)[..len]
        }))
    }

    pub fn capacity(&self, slot: &str) -> usize {
        self.decls
            .iter()
            .find(|d| d.name == slot)
            .and_then(|d| d.columns.first().map(|c| (d.name, c.name)))
            .and_then(|k| self.columns.get(&k))
            .map(|c| c.len)
            .unwrap_or(0)
    }

    pub fn queue_len(&self, queue: &str) -> usize {
        self.queue_len.get(queue).map(|l| *l.borrow()).unwrap_or(0)
    }

    pub fn set_queue_len(&self, queue: &str, len: usize) -> Result<(), PipelineError> {
        let cap = self.capacity(queue);
        let l = self
            .queue_len
            .get(queue)
            .ok_or_else(|| PipelineError::Slot(format!("{queue} is not a queue")))?;
        if len > cap {
            return Err(PipelineError::Slot(format!(
                "queue {queue} overflow: {len} > capacity {cap}"
            )));
        }
        *l.borrow_mut() = len;
        Ok(())
    }

    /// Queue items (the first `len` entries of its index column).
    pub fn queue(&self, queue: &str) -> Result<Ref<'_, [u32]>, PipelineError> {
        let len = self.queue_len(queue);
        Ok(Ref::map(self.get::<u32>(queue, QUEUE_ITEMS)?, |s| {
            &s[..len]
        }))
    }

    pub fn add_counter(&mut self, name: &'static str) {
        self.counters
            .entry(name)
            .or_insert_with(|| AtomicU64::new(0));
    }

    pub fn count(&self, name: &str, n: u64) {
        if let Some(c) = self.counters.get(name) {
            c.fetch_add(n, Ordering::Relaxed);
        }
    }

    pub fn counter(&self, name: &str) -> u64 {
        self.counters
            .get(name)
            .map(|c| c.load(Ordering::Relaxed))
            .unwrap_or(0)
    }

    pub fn counters(&self) -> Vec<(&'static str, u64)> {
        let mut v: Vec<_> = self
            .counters
            .iter()
            .map(|(k, c)| (*k, c.load(Ordering::Relaxed)))
            .collect();
        v.sort();
        v
    }
}

/// What a CPU kernel sees: the store, restricted to the columns its stage declared.
pub struct CpuCtx<'a, R> {
    pub store: &'a SlotStore,
    pub res: &'a R,
    pub stage: &'static str,
    pub reads: &'a [SlotUse],
    pub writes: &'a [SlotUse],
}

impl<'a, R> CpuCtx<'a, R> {
    fn check(
        &self,
        uses: &[SlotUse],
        slot: &str,
        column: &str,
        what: &str,
    ) -> Result<(), PipelineError> {
        if uses.iter().any(|u| u.slot == slot && u.column == column) {
            Ok(())
        } else {
            Err(PipelineError::Undeclared {
                stage: self.stage.to_string(),
                access: what.to_string(),
                slot: format!("{slot}.{column}"),
            })
        }
    }

    /// A column the stage declared it reads (or writes: a written column may be read back).
    pub fn read<T: Elem>(&self, slot: &str, column: &str) -> Result<Ref<'a, [T]>, PipelineError> {
        if self.check(self.reads, slot, column, "read").is_err() {
            self.check(self.writes, slot, column, "read")?;
        }
        self.store.get(slot, column)
    }

    /// A column the stage declared it writes.
    pub fn write<T: Elem>(
        &self,
        slot: &str,
        column: &str,
    ) -> Result<RefMut<'a, [T]>, PipelineError> {
        self.check(self.writes, slot, column, "write")?;
        self.store.get_mut(slot, column)
    }

    /// The live items of a queue the stage reads.
    pub fn queue(&self, queue: &str) -> Result<Ref<'a, [u32]>, PipelineError> {
        if self.check(self.reads, queue, QUEUE_ITEMS, "read").is_err() {
            self.check(self.writes, queue, QUEUE_ITEMS, "read")?;
        }
        self.store.queue(queue)
    }

    /// Replace the contents of a queue the stage writes.
    pub fn set_queue(&self, queue: &str, items: &[u32]) -> Result<(), PipelineError> {
        self.check(self.writes, queue, QUEUE_ITEMS, "write")?;
        {
            let mut q = self.store.get_mut::<u32>(queue, QUEUE_ITEMS)?;
            if items.len() > q.len() {
                return Err(PipelineError::Slot(format!(
                    "queue {queue} overflow: {} > capacity {}",
                    items.len(),
                    q.len()
                )));
            }
            q[..items.len()].copy_from_slice(items);
        }
        self.store.set_queue_len(queue, items.len())
    }

    pub fn count(&self, name: &str, n: u64) {
        self.store.count(name, n)
    }
}
