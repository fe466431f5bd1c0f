//! The SDO client against the simulated EPOS4's SDO server over the in-memory bus: the bytes
//! actually exchanged for expedited and segmented transfers, abort codes decoded into errors,
//! timeouts (with the client's abort), and a server that breaks the toggle rule.

use drivers::can::{CanBus, CanFrame, FrameFilter, MemoryBus, SimulatedNode};
use drivers::canopen::{NodeId, SdoAbortCode, SdoClient, SdoError, cob};
use drivers::sim::{SimEpos4, SimEpos4Config};
use embedded_can::Frame;
use std::sync::{Arc, Mutex};
use std::time::Duration;

fn n(id: u8) -> NodeId {
    NodeId::new(id).unwrap()
}

fn setup() -> (MemoryBus, drivers::can::BusPort, SdoClient) {
    let bus = MemoryBus::new();
    SimEpos4::new(SimEpos4Config::new(n(3), 50.0))
        .unwrap()
        .attach(&bus);
    let port = bus.port();
    bus.advance(Duration::from_millis(1));
    (bus, port, SdoClient::new(n(3), Duration::from_millis(20)))
}

fn ignore(_: &CanFrame, _: Duration) {}

fn traffic(bus: &MemoryBus) -> Vec<(u16, Vec<u8>)> {
    bus.take_trace()
        .into_iter()
        .filter(|e| !e.dropped)
        .map(|e| (e.frame.standard_id().unwrap(), e.frame.data().to_vec()))
        .filter(|(id, _)| *id == 0x603 || *id == 0x583)
        .collect()
}

#[test]
fn expedited_transfers_on_the_wire() {
    let (bus, mut port, sdo) = setup();
    bus.enable_trace();
    sdo.download(&mut port, 0x6072, 0, &500u16.to_le_bytes(), &mut ignore)
        .unwrap();
    let value = sdo.upload(&mut port, 0x6072, 0, &mut ignore).unwrap();
    assert_eq!(value, 500u16.to_le_bytes());
    assert_eq!(
        traffic(&bus),
        vec![
            (0x603, vec![0x2B, 0x72, 0x60, 0x00, 0xF4, 0x01, 0x00, 0x00]),
            (0x583, vec![0x60, 0x72, 0x60, 0x00, 0x00, 0x00, 0x00, 0x00]),
            (0x603, vec![0x40, 0x72, 0x60, 0x00, 0x00, 0x00, 0x00, 0x00]),
            (0x583, vec![0x4B, 0x72, 0x60, 0x00, 0xF4, 0x01, 0x00, 0x00]),
        ]
    );
    let device_type = sdo.upload(&mut port, 0x1000, 0, &mut ignore).unwrap();
    assert_eq!(device_type, [0x92, 0x01, 0x02, 0x00]);
}

#[test]
fn segmented_upload_on_the_wire() {
    let (bus, mut port, sdo) = setup();
    bus.enable_trace();
    let name = sdo.upload(&mut port, 0x1008, 0, &mut ignore).unwrap();
    assert_eq!(name, b"EPOS4 (simulated)");
    assert_eq!(
        traffic(&bus),
        vec![
            (0x603, vec![0x40, 0x08, 0x10, 0x00, 0, 0, 0, 0]),
            (0x583, vec![0x41, 0x08, 0x10, 0x00, 0x11, 0, 0, 0]),
            (0x603, vec![0x60, 0, 0, 0, 0, 0, 0, 0]),
            (0x583, vec![0x00, b'E', b'P', b'O', b'S', b'4', b' ', b'(']),
            (0x603, vec![0x70, 0, 0, 0, 0, 0, 0, 0]),
            (0x583, vec![0x10, b's', b'i', b'm', b'u', b'l', b'a', b't']),
            (0x603, vec![0x60, 0, 0, 0, 0, 0, 0, 0]),
            (0x583, vec![0x09, b'e', b'd', b')', 0, 0, 0, 0]),
        ]
    );
}

#[test]
fn segmented_download_round_trip() {
    let (bus, mut port, sdo) = setup();
    bus.enable_trace();
    let program: Vec<u8> = (0..10).collect();
    sdo.download(&mut port, 0x1F50, 1, &program, &mut ignore)
        .unwrap();
    assert_eq!(
        traffic(&bus),
        vec![
            (0x603, vec![0x21, 0x50, 0x1F, 0x01, 0x0A, 0, 0, 0]),
            (0x583, vec![0x60, 0x50, 0x1F, 0x01, 0, 0, 0, 0]),
            (0x603, vec![0x00, 0, 1, 2, 3, 4, 5, 6]),
            (0x583, vec![0x20, 0, 0, 0, 0, 0, 0, 0]),
            (0x603, vec![0x19, 7, 8, 9, 0, 0, 0, 0]),
            (0x583, vec![0x30, 0, 0, 0, 0, 0, 0, 0]),
        ]
    );
    assert_eq!(
        sdo.upload(&mut port, 0x1F50, 1, &mut ignore).unwrap(),
        program
    );
    // A long value: 300 bytes, 43 segments, both ways.
    let long: Vec<u8> = (0..300).map(|i| (i * 7 % 256) as u8).collect();
    sdo.download(&mut port, 0x1F50, 1, &long, &mut ignore)
        .unwrap();
    assert_eq!(sdo.upload(&mut port, 0x1F50, 1, &mut ignore).unwrap(), long);
    // Beyond the object's 1024 bytes the server refuses at initiation.
    let too_long = vec![0u8; 2000];
    let e = sdo
        .download(&mut port, 0x1F50, 1, &too_long, &mut ignore)
        .unwrap_err();
    assert_eq!(e.abort_code(), Some(SdoAbortCode::LENGTH_TOO_HIGH), "{e}");
}

#[test]
fn aborts_are_decoded() {
    let (_bus, mut port, sdo) = setup();
    let cases: [(u16, u8, Option<&[u8]>, SdoAbortCode); 7] = [
        (0x2222, 0, None, SdoAbortCode::NO_OBJECT),
        (0x6041, 7, None, SdoAbortCode::NO_SUBINDEX),
        (0x6041, 0, Some(&[0, 0]), SdoAbortCode::READ_ONLY),
        (
            0x6040,
            0,
            Some(&[0, 0, 0, 0]),
            SdoAbortCode::LENGTH_TOO_HIGH,
        ),
        (0x6040, 0, Some(&[0]), SdoAbortCode::LENGTH_TOO_LOW),
        // Only cyclic synchronous torque is simulated: CSP is refused.
        (0x6060, 0, Some(&[8]), SdoAbortCode::INVALID_VALUE),
        // PDO mapping is refused while the PDO is valid.
        (
            0x1A00,
            1,
            Some(&[0x20, 0x00, 0x64, 0x60]),
            SdoAbortCode::DEVICE_STATE,
        ),
    ];
    for (index, subindex, write, code) in cases {
        let result = match write {
            None => sdo
                .upload(&mut port, index, subindex, &mut ignore)
                .map(|_| ()),
            Some(data) => sdo.download(&mut port, index, subindex, data, &mut ignore),
        };
        match result {
            Err(SdoError::Aborted {
                index: i,
                subindex: s,
                code: c,
                ..
            }) => {
                assert_eq!((i, s, c), (index, subindex, code), "{index:#x}:{subindex}");
            }
            other => panic!("{index:#x}:{subindex}: expected abort {code}, got {other:?}"),
        }
    }
    let e = sdo.upload(&mut port, 0x2222, 0, &mut ignore).unwrap_err();
    assert_eq!(
        e.to_string(),
        "SDO 0x2222:00 on node 3: aborted by the server: 0x06020000 (object does not exist in the object dictionary)"
    );
}

#[test]
fn timeout_sends_an_abort_and_reports_after_the_timeout() {
    let (bus, mut port, sdo) = setup();
    bus.drop_matching(FrameFilter::id(0x583));
    bus.enable_trace();
    let start = port.now();
    let e = sdo.upload(&mut port, 0x6041, 0, &mut ignore).unwrap_err();
    let waited = port.now() - start;
    assert!(matches!(e, SdoError::Timeout { .. }), "{e:?}");
    assert!(
        waited >= Duration::from_millis(20) && waited <= Duration::from_millis(21),
        "{waited:?}"
    );
    let sent: Vec<_> = traffic(&bus)
        .into_iter()
        .filter(|(id, _)| *id == 0x603)
        .collect();
    assert_eq!(
        sent.last().unwrap().1,
        vec![0x80, 0x41, 0x60, 0x00, 0x00, 0x00, 0x04, 0x05]
    );
    // Frames that arrive meanwhile are handed to the caller.
    bus.clear_drops();
    let seen = Arc::new(Mutex::new(Vec::new()));
    let record = seen.clone();
    let mut other =
        move |f: &CanFrame, _: Duration| record.lock().unwrap().push(f.standard_id().unwrap());
    let mut producer = bus.port();
    producer
        .send(&CanFrame::standard(0x183, &[1, 2]).unwrap())
        .unwrap();
    sdo.upload(&mut port, 0x6041, 0, &mut other).unwrap();
    assert!(seen.lock().unwrap().contains(&0x183));
}

/// A server that answers every upload segment with the toggle bit stuck at 0.
struct StuckToggle;

impl SimulatedNode for StuckToggle {
    fn on_frame(&mut self, frame: &CanFrame, _now: Duration, out: &mut Vec<CanFrame>) {
        if frame.standard_id() != Some(cob::sdo_rx(n(9))) {
            return;
        }
        let reply: [u8; 8] = match frame.data()[0] >> 5 {
            2 => [
                0x41,
                frame.data()[1],
                frame.data()[2],
                frame.data()[3],
                14,
                0,
                0,
                0,
            ],
            3 => [0x00, 1, 2, 3, 4, 5, 6, 7],
            _ => return,
        };
        out.push(CanFrame::standard(cob::sdo_tx(n(9)), &reply).unwrap());
    }
    fn advance_to(&mut self, _now: Duration, _out: &mut Vec<CanFrame>) {}
}

#[test]
fn toggle_violation_is_a_protocol_error_with_abort() {
    let bus = MemoryBus::new();
    bus.attach(Arc::new(Mutex::new(StuckToggle)));
    let mut port = bus.port();
    bus.enable_trace();
    let sdo = SdoClient::new(n(9), Duration::from_millis(10));
    let e = sdo.upload(&mut port, 0x1008, 0, &mut ignore).unwrap_err();
    assert!(matches!(e, SdoError::Protocol { .. }), "{e:?}");
    let last = bus.take_trace().last().unwrap().frame;
    assert_eq!(last.standard_id(), Some(0x609));
    assert_eq!(
        last.data(),
        &[0x80, 0x08, 0x10, 0x00, 0x00, 0x00, 0x03, 0x05]
    );
}
