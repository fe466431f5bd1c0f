//! A control cycle allocates nothing: `Controller::step` of the default heel slide, mid-routine,
//! against the simulated devices (what `knee-rehab bench`'s `controller/step` times on recorded
//! readings), counted by a global allocator that counts.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use runtime::bench::StepSession;
use runtime::model::generated::{GeneratedDevice, GeneratedLeg};
use runtime::session::{Rig, SessionSpec};
use runtime::setup::place_patient;

struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: forwarded as is.
        unsafe { System.alloc(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: forwarded as is.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn a_control_cycle_allocates_nothing() {
    let session = StepSession::default_heel_slide().unwrap();
    let (_, leg) = place_patient(&session.patient, &session.targets).unwrap();
    let spec = SessionSpec::new(session.settings.clone());
    let mut rig = Rig::new(
        GeneratedLeg::new(leg).unwrap(),
        GeneratedDevice::new(),
        &spec,
    )
    .unwrap();
    // Into the first warm-up flexion (the controller running, the IMUs delivering).
    while rig.world.time() < 5.0 {
        rig.step().unwrap();
    }
    let mut allocations = 0;
    for _ in 0..1000 {
        rig.world.advance().unwrap();
        let t = rig.world.time();
        let before = ALLOCATIONS.load(Ordering::Relaxed);
        let report = rig.controller.step(&mut rig.io, t);
        allocations += ALLOCATIONS.load(Ordering::Relaxed) - before;
        assert_eq!(report.mode, runtime::control::Mode::Running);
    }
    assert_eq!(allocations, 0, "allocations in 1000 control cycles");
}
