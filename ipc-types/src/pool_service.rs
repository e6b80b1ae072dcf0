//! The project's iceoryx2 service type: identical to `ipc::Service` (the same shared memory,
//! connections, events and monitoring, so it talks to the same resources) except for its
//! `ArcThreadSafetyPolicy`, which takes its blocks from a fixed-capacity pool in static memory
//! instead of the heap.
//!
//! Why: iceoryx2 0.10 wraps the bookkeeping of every loaned sample in the service's
//! `ArcThreadSafetyPolicy` (`ChunkMutSharedState::new`); `ipc::Service`'s `SingleThreaded` is an
//! `Rc::new`, one heap allocation per published sample, three per controller tick. Here the
//! same reference-counted box lives in a [`BLOCK_SIZE`]-byte block of a pool of [`BLOCKS`]
//! blocks that is part of the binary's static data (no heap, mapped and locked with the rest
//! of the process by `mlockall`), handed out and returned in O(1) by a lock-free free list.
//!
//! Honest counting: a value that does not fit a block (larger than [`BLOCK_SIZE`] or aligned
//! beyond [`BLOCK_ALIGN`]), or that arrives while every block is taken, goes to the heap as
//! before (an `Rc`), so the counting allocator still sees it; [`stats`] reports every take of
//! the pool, the blocks in use, the high-water mark and the times the pool was found empty.
//!
//! Like `SingleThreaded`, the policy is neither `Send` nor `Sync`: ports of this service stay
//! on the thread that made them. The pool itself is shared by every thread of the process.

use core::cell::{Cell, UnsafeCell};
use core::fmt::Debug;
use core::marker::PhantomData;
use core::mem::{align_of, size_of, MaybeUninit};
use core::ops::Deref;
use core::ptr::NonNull;
use iceoryx2_bb_elementary_traits::testing::abandonable::Abandonable;
use iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend;
use iceoryx2_cal::arc_sync_policy::{ArcSyncPolicy, ArcSyncPolicyCreationError, LockGuard};
use iceoryx2_cal::shm_allocator::bump_allocator::BumpAllocator;
use iceoryx2_cal::shm_allocator::pool_allocator::PoolAllocator;
use iceoryx2_cal::*;
use std::rc::Rc;
use std::sync::atomic::{AtomicU32, AtomicU64, Ordering};

/// Bytes of one pool block (the reference count and the value).
pub const BLOCK_SIZE: usize = 256;
/// Alignment of every block.
pub const BLOCK_ALIGN: usize = 64;
/// Blocks in the pool. A controller holds about 30 long-lived boxes (node, services, ports)
/// plus one per sample on loan (at most two per publisher); a recorder with a dozen ports about
/// 100. 1024 blocks are 256 KiB of static memory.
pub const BLOCKS: usize = 1024;

#[repr(C, align(64))]
struct Block(UnsafeCell<MaybeUninit<[u8; BLOCK_SIZE]>>);

const _: () = assert!(align_of::<Block>() == BLOCK_ALIGN && size_of::<Block>() == BLOCK_SIZE);

/// The free list is a Treiber stack of block indices; `head` packs a tag (high 32 bits, bumped
/// on every change against ABA) and `index + 1` (low 32 bits, 0 = empty). Blocks never handed
/// out yet are `fresh..BLOCKS`, so the pool needs no initialisation loop.
struct Pool {
    blocks: [Block; BLOCKS],
    next: [AtomicU32; BLOCKS],
    head: AtomicU64,
    fresh: AtomicU32,
    takes: AtomicU64,
    in_use: AtomicU64,
    high_water: AtomicU64,
    exhausted: AtomicU64,
    heap: AtomicU64,
}

// SAFETY: a block is written only by the one owner that took it from the free list; the
// list itself is atomics.
unsafe impl Sync for Pool {}

static POOL: Pool = Pool {
    blocks: [const { Block(UnsafeCell::new(MaybeUninit::uninit())) }; BLOCKS],
    next: [const { AtomicU32::new(0) }; BLOCKS],
    head: AtomicU64::new(0),
    fresh: AtomicU32::new(0),
    takes: AtomicU64::new(0),
    in_use: AtomicU64::new(0),
    high_water: AtomicU64::new(0),
    exhausted: AtomicU64::new(0),
    heap: AtomicU64::new(0),
};

impl Pool {
    fn take(&self) -> Option<u32> {
        let mut h = self.head.load(Ordering::Acquire);
        let i = loop {
            let top = (h & 0xffff_ffff) as u32;
            if top == 0 {
                break self
                    .fresh
                    .fetch_update(Ordering::Relaxed, Ordering::Relaxed, |f| {
                        ((f as usize) < BLOCKS).then_some(f + 1)
                    })
                    .ok()?;
            }
            let next = self.next[(top - 1) as usize].load(Ordering::Relaxed);
            let new = (((h >> 32) + 1) << 32) | u64::from(next);
            match self
                .head
                .compare_exchange_weak(h, new, Ordering::AcqRel, Ordering::Acquire)
            {
                Ok(_) => break top - 1,
                Err(now) => h = now,
            }
        };
        self.takes.fetch_add(1, Ordering::Relaxed);
        let n = self.in_use.fetch_add(1, Ordering::Relaxed) + 1;
        self.high_water.fetch_max(n, Ordering::Relaxed);
        Some(i)
    }

    fn give(&self, i: u32) {
        let mut h = self.head.load(Ordering::Acquire);
        loop {
            self.next[i as usize].store((h & 0xffff_ffff) as u32, Ordering::Relaxed);
            let new = (((h >> 32) + 1) << 32) | u64::from(i + 1);
            match self
                .head
                .compare_exchange_weak(h, new, Ordering::AcqRel, Ordering::Acquire)
            {
                Ok(_) => break,
                Err(now) => h = now,
            }
        }
        self.in_use.fetch_sub(1, Ordering::Relaxed);
    }
}

/// The pool's counters since the process started.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct PoolStats {
    /// Blocks handed out (one per box created in the pool).
    pub takes: u64,
    /// Blocks in use now.
    pub in_use: u64,
    /// The most blocks in use at once.
    pub high_water: u64,
    /// Boxes that would have fitted but found every block taken (they went to the heap).
    pub exhausted: u64,
    /// Boxes that went to the heap (too large, too aligned, or the pool empty).
    pub heap: u64,
}

/// The pool's counters.
pub fn stats() -> PoolStats {
    PoolStats {
        takes: POOL.takes.load(Ordering::Relaxed),
        in_use: POOL.in_use.load(Ordering::Relaxed),
        high_water: POOL.high_water.load(Ordering::Relaxed),
        exhausted: POOL.exhausted.load(Ordering::Relaxed),
        heap: POOL.heap.load(Ordering::Relaxed),
    }
}

#[repr(C)]
struct Inner<T> {
    refs: Cell<usize>,
    value: T,
}

const fn fits<T>() -> bool {
    size_of::<Inner<T>>() <= BLOCK_SIZE && align_of::<Inner<T>>() <= BLOCK_ALIGN
}

enum Repr<T> {
    Pool {
        inner: NonNull<Inner<T>>,
        block: u32,
    },
    Heap(Rc<T>),
}

/// The reference-counted, single-threaded box of [`Service`]: `Rc` semantics, its memory a
/// pool block when the value fits and a block is free, the heap otherwise.
pub struct Pooled<T: Send + Debug + Abandonable> {
    repr: Repr<T>,
    // Neither Send nor Sync, as `SingleThreaded`.
    _single_threaded: PhantomData<*const ()>,
}

impl<T: Send + Debug + Abandonable> Pooled<T> {
    fn value(&self) -> &T {
        match &self.repr {
            // SAFETY: the block holds a live `Inner<T>` while any handle exists.
            Repr::Pool { inner, .. } => unsafe { &inner.as_ref().value },
            Repr::Heap(rc) => rc,
        }
    }

    /// True when the value lives in a pool block (for tests).
    pub fn is_pooled(&self) -> bool {
        matches!(self.repr, Repr::Pool { .. })
    }
}

impl<T: Send + Debug + Abandonable> Debug for Pooled<T> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("Pooled")
            .field("pooled", &self.is_pooled())
            .field("data", self.value())
            .finish()
    }
}

impl<T: Send + Debug + Abandonable> Clone for Pooled<T> {
    fn clone(&self) -> Self {
        let repr = match &self.repr {
            Repr::Pool { inner, block } => {
                // SAFETY: live while `self` exists.
                let refs = unsafe { &inner.as_ref().refs };
                refs.set(refs.get() + 1);
                Repr::Pool {
                    inner: *inner,
                    block: *block,
                }
            }
            Repr::Heap(rc) => Repr::Heap(rc.clone()),
        };
        Self {
            repr,
            _single_threaded: PhantomData,
        }
    }
}

impl<T: Send + Debug + Abandonable> Drop for Pooled<T> {
    fn drop(&mut self) {
        if let Repr::Pool { inner, block } = self.repr {
            // SAFETY: live while this handle exists; the last handle drops the value and
            // returns the block, and no handle is left to use it afterwards.
            unsafe {
                let refs = &inner.as_ref().refs;
                let n = refs.get() - 1;
                refs.set(n);
                if n == 0 {
                    core::ptr::drop_in_place(inner.as_ptr());
                    POOL.give(block);
                }
            }
        }
    }
}

impl<T: Send + Debug + Abandonable> Abandonable for Pooled<T> {
    unsafe fn abandon_in_place(mut this: NonNull<Self>) {
        // SAFETY (whole body): the caller hands over a valid handle and forgets it afterwards.
        let this = unsafe { this.as_mut() };
        match &mut this.repr {
            Repr::Pool { inner, block } => {
                let refs = unsafe { inner.as_ref().refs.get() };
                if refs == 1 {
                    // The last handle: abandon the value (its destructor never runs) and
                    // return the block.
                    unsafe {
                        T::abandon_in_place(NonNull::from_mut(&mut (*inner.as_ptr()).value));
                    }
                    POOL.give(*block);
                } else {
                    unsafe { inner.as_ref().refs.set(refs - 1) };
                }
            }
            Repr::Heap(rc) => {
                if let Some(value) = Rc::get_mut(rc) {
                    unsafe { T::abandon_in_place(NonNull::from_mut(value)) };
                } else {
                    unsafe { core::ptr::drop_in_place(rc) };
                }
            }
        }
    }
}

/// The lock guard of [`Pooled`]: a plain reference (single-threaded, nothing to lock).
pub struct Guard<'parent, T> {
    value: &'parent T,
}

impl<T> Deref for Guard<'_, T> {
    type Target = T;
    fn deref(&self) -> &T {
        self.value
    }
}

impl<'parent, T: Send + Debug + Abandonable> LockGuard<'parent, T> for Guard<'parent, T> {}

impl<T: Send + Debug + Abandonable> ArcSyncPolicy<T> for Pooled<T> {
    type LockGuard<'parent>
        = Guard<'parent, T>
    where
        Self: 'parent,
        T: 'parent;

    fn new(value: T) -> Result<Self, ArcSyncPolicyCreationError> {
        let block = if fits::<T>() {
            let b = POOL.take();
            if b.is_none() {
                POOL.exhausted.fetch_add(1, Ordering::Relaxed);
            }
            b
        } else {
            None
        };
        let repr = match block {
            Some(block) => {
                let inner = POOL.blocks[block as usize].0.get().cast::<Inner<T>>();
                // SAFETY: the block is ours alone, large and aligned enough (`fits`).
                unsafe {
                    inner.write(Inner {
                        refs: Cell::new(1),
                        value,
                    })
                };
                Repr::Pool {
                    // SAFETY: a pointer into a static.
                    inner: unsafe { NonNull::new_unchecked(inner) },
                    block,
                }
            }
            None => {
                POOL.heap.fetch_add(1, Ordering::Relaxed);
                Repr::Heap(Rc::new(value))
            }
        };
        Ok(Self {
            repr,
            _single_threaded: PhantomData,
        })
    }

    fn lock(&self) -> Self::LockGuard<'_> {
        Guard {
            value: self.value(),
        }
    }
}

/// `ipc::Service` with [`Pooled`] as its thread-safety policy.
#[derive(Debug, Clone)]
pub struct Service {}

impl iceoryx2::service::Service for Service {
    type StaticStorage = static_storage::recommended::Ipc;
    type ConfigSerializer = serialize::recommended::Recommended;
    type PersistentDynamicStorage<T: Debug + Send + Sync + ZeroCopySend + 'static> =
        dynamic_storage::recommended::PersistentIpc<T>;
    type Bag = bag::recommended::Recommended;
    type DynamicStorage<T: Debug + Send + Sync + ZeroCopySend + 'static> =
        dynamic_storage::recommended::Ipc<T>;
    type ServiceNameHasher = hash::recommended::Recommended;
    type SharedMemory = shared_memory::recommended::Ipc<PoolAllocator>;
    type ResizableSharedMemory = resizable_shared_memory::recommended::Ipc<PoolAllocator>;
    type Connection = zero_copy_connection::recommended::Ipc;
    type Event = event::recommended::Ipc;
    type Monitoring = monitoring::recommended::Ipc;
    type Reactor = reactor::recommended::Ipc;
    type ArcThreadSafetyPolicy<T: Send + Debug + Abandonable> = Pooled<T>;
    type BlackboardMgmt<KeyType: Send + Sync + Debug + ZeroCopySend + 'static> =
        dynamic_storage::recommended::Ipc<KeyType>;
    type BlackboardPayload = shared_memory::recommended::Ipc<BumpAllocator>;
    type UniqueId = iceoryx2::unique_id_generator::unique_system_id::UniqueSystemId;
}

impl iceoryx2::service::internal::ServiceInternal<Service> for Service {}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug)]
    struct Probe<'a>(&'a Cell<u32>, u64);
    // SAFETY: test-only; used on one thread.
    unsafe impl Send for Probe<'_> {}
    impl Abandonable for Probe<'_> {
        unsafe fn abandon_in_place(_: NonNull<Self>) {}
    }
    impl Drop for Probe<'_> {
        fn drop(&mut self) {
            self.0.set(self.0.get() + 1);
        }
    }

    #[test]
    fn a_box_lives_in_a_block_until_its_last_handle_drops() {
        let drops = Cell::new(0);
        let before = stats().takes;
        let a = Pooled::new(Probe(&drops, 7)).unwrap();
        assert!(a.is_pooled());
        assert!(stats().takes > before);
        let b = a.clone();
        assert_eq!(b.lock().1, 7);
        drop(a);
        assert_eq!(drops.get(), 0, "one handle is left");
        drop(b);
        assert_eq!(drops.get(), 1, "the value is dropped with the last handle");
    }

    #[test]
    fn a_value_too_large_for_a_block_goes_to_the_heap() {
        #[derive(Debug)]
        struct Big([u8; 4 * BLOCK_SIZE]);
        impl Abandonable for Big {
            unsafe fn abandon_in_place(_: NonNull<Self>) {}
        }
        let before = stats().heap;
        let big = Pooled::new(Big([3; 4 * BLOCK_SIZE])).unwrap();
        assert!(!big.is_pooled());
        assert!(stats().heap > before);
        assert_eq!(big.lock().0[17], 3);
    }
}
