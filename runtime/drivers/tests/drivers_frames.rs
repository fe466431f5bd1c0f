//! Byte-for-byte frame formats against hand-assembled CiA 301 / CiA 402 layouts: NMT, SYNC,
//! heartbeat, EMCY, SDO (expedited, segmented, abort, both directions), PDO mapping entries,
//! the PDO reconfiguration sequence and PDO payloads.

use drivers::can::CanFrame;
use drivers::canopen::cob::{self, Service};
use drivers::canopen::emcy::{Emergency, codes};
use drivers::canopen::pdo::{MappedObject, PdoConfig, PdoDirection, PdoMapping, disable_write};
use drivers::canopen::sdo::{
    Initiate, SdoFrameError, SdoRequest, SdoResponse, initiate_for, segment_at,
};
use drivers::canopen::sync::SyncProducer;
use drivers::canopen::{
    NmtCommand, NmtState, NmtTarget, NodeId, PdoNumber, SdoAbortCode, heartbeat, nmt,
};
use drivers::cia402::epos4::{quick_stop_frame, tpdo1_mapping};
use embedded_can::Frame;

fn n(id: u8) -> NodeId {
    NodeId::new(id).unwrap()
}

fn bytes(f: &CanFrame) -> (u16, Vec<u8>) {
    (f.standard_id().unwrap(), f.data().to_vec())
}

#[test]
fn can_frame_implements_embedded_can_frame() {
    let f = CanFrame::standard(0x185, &[1, 2, 3]).unwrap();
    assert_eq!(f.dlc(), 3);
    assert_eq!(f.data(), &[1, 2, 3]);
    assert!(f.is_standard() && f.is_data_frame());
    assert_eq!(format!("{f:?}"), "185#010203");
    assert!(CanFrame::standard(0x800, &[]).is_err());
    assert!(CanFrame::standard(0x100, &[0; 9]).is_err());
    assert!(<CanFrame as Frame>::new(embedded_can::StandardId::new(1).unwrap(), &[0; 9]).is_none());
    let r = CanFrame::new_remote(embedded_can::StandardId::new(0x701).unwrap(), 1).unwrap();
    assert!(r.is_remote_frame() && r.dlc() == 1 && r.data().is_empty());
}

#[test]
fn node_ids_and_cob_ids() {
    assert!(NodeId::new(0).is_err() && NodeId::new(128).is_err());
    let node = n(5);
    assert_eq!(cob::emcy(node), 0x085);
    assert_eq!(cob::tpdo(node, PdoNumber::FIRST), 0x185);
    assert_eq!(cob::tpdo(node, PdoNumber::FOURTH), 0x485);
    assert_eq!(cob::rpdo(node, PdoNumber::FIRST), 0x205);
    assert_eq!(cob::rpdo(node, PdoNumber::SECOND), 0x305);
    assert_eq!(cob::sdo_tx(node), 0x585);
    assert_eq!(cob::sdo_rx(node), 0x605);
    assert_eq!(cob::heartbeat(node), 0x705);
    assert_eq!(cob::classify(0x000), Service::Nmt);
    assert_eq!(cob::classify(0x080), Service::Sync);
    assert_eq!(cob::classify(0x085), Service::Emergency(node));
    assert_eq!(cob::classify(0x285), Service::Tpdo(PdoNumber::SECOND, node));
    assert_eq!(cob::classify(0x705), Service::Heartbeat(node));
    assert_eq!(cob::classify(0x7E5), Service::Unknown(0x7E5));
}

#[test]
fn nmt_frames() {
    let cases = [
        (NmtCommand::Start, NmtTarget::Node(n(5)), [0x01, 0x05]),
        (NmtCommand::Stop, NmtTarget::All, [0x02, 0x00]),
        (
            NmtCommand::EnterPreOperational,
            NmtTarget::Node(n(5)),
            [0x80, 0x05],
        ),
        (NmtCommand::ResetNode, NmtTarget::Node(n(127)), [0x81, 0x7F]),
        (NmtCommand::ResetCommunication, NmtTarget::All, [0x82, 0x00]),
    ];
    for (command, target, expected) in cases {
        let f = nmt::command_frame(command, target).unwrap();
        assert_eq!(bytes(&f), (0x000, expected.to_vec()));
        assert_eq!(nmt::decode_command(f.data()), Some((command, target)));
    }
    assert_eq!(nmt::decode_command(&[0x03, 0x05]), None);
    assert_eq!(nmt::decode_command(&[0x01]), None);
}

#[test]
fn sync_frames_with_and_without_counter() {
    let mut plain = SyncProducer::new();
    assert_eq!(bytes(&plain.next_frame().unwrap()), (0x080, vec![]));
    let mut counted = SyncProducer::with_counter(3).unwrap();
    let counters: Vec<Vec<u8>> = (0..5)
        .map(|_| counted.next_frame().unwrap().data().to_vec())
        .collect();
    assert_eq!(counters, vec![vec![1], vec![2], vec![3], vec![1], vec![2]]);
    assert!(SyncProducer::with_counter(1).is_err());
    assert!(SyncProducer::with_counter(241).is_err());
}

#[test]
fn heartbeat_frames_and_consumer_entries() {
    let node = n(5);
    for (state, code) in [
        (NmtState::BootUp, 0x00),
        (NmtState::Stopped, 0x04),
        (NmtState::Operational, 0x05),
        (NmtState::PreOperational, 0x7F),
    ] {
        let f = heartbeat::frame(node, state).unwrap();
        assert_eq!(bytes(&f), (0x705, vec![code]));
        assert_eq!(heartbeat::decode(f.data()), Some(state));
    }
    // Bit 7 is the node-guarding toggle, ignored.
    assert_eq!(heartbeat::decode(&[0x85]), Some(NmtState::Operational));
    assert_eq!(heartbeat::decode(&[0x01]), None);
    assert_eq!(heartbeat::consumer_entry(n(100), 50), 0x0064_0032);
    assert_eq!(heartbeat::decode_consumer_entry(0x0064_0032), (100, 50));
}

#[test]
fn emcy_frames_are_decoded() {
    let e = Emergency::new(codes::OVERCURRENT, 0x03, [1, 2, 3, 4, 5]);
    let f = e.frame(n(5)).unwrap();
    assert_eq!(
        bytes(&f),
        (0x085, vec![0x10, 0x23, 0x03, 0x01, 0x02, 0x03, 0x04, 0x05])
    );
    let d = Emergency::from_bytes(&[0x30, 0x81, 0x11, 0xAA, 0, 0, 0, 0xBB]).unwrap();
    assert_eq!(d.error_code, 0x8130);
    assert_eq!(d.error_register.0, 0x11);
    assert_eq!(d.error_register.flags(), vec!["generic", "communication"]);
    assert_eq!(d.manufacturer, [0xAA, 0, 0, 0, 0xBB]);
    assert_eq!(d.class(), "life guard or heartbeat error");
    assert!(!d.is_reset());
    assert!(Emergency::from_bytes(&[0; 8]).unwrap().is_reset());
    assert_eq!(
        Emergency::from_bytes(&[0x10, 0x42, 0x09]).unwrap().class(),
        "temperature"
    );
    assert_eq!(
        Emergency::from_bytes(&[0x11, 0x86, 0x20, 0, 0, 0, 0, 0])
            .unwrap()
            .class(),
        "following error"
    );
    assert!(Emergency::from_bytes(&[0x10]).is_none());
    let text = e.to_string();
    assert!(
        text.contains("0x2310") && text.contains("current"),
        "{text}"
    );
}

fn req(r: SdoRequest) -> Vec<u8> {
    let b = r.encode().unwrap().to_vec();
    assert_eq!(SdoRequest::decode(&b).unwrap(), r, "request round trip");
    b
}

fn resp(r: SdoResponse) -> Vec<u8> {
    let b = r.encode().unwrap().to_vec();
    assert_eq!(SdoResponse::decode(&b).unwrap(), r, "response round trip");
    b
}

#[test]
fn sdo_expedited_download_and_upload() {
    let dl = |index, subindex, data: &[u8]| {
        req(SdoRequest::InitiateDownload {
            index,
            subindex,
            initiate: Initiate::Expedited(data.to_vec()),
        })
    };
    // 1, 2, 3 and 4 data bytes: n = 3, 2, 1, 0.
    assert_eq!(
        dl(0x6060, 0, &[0x0A]),
        [0x2F, 0x60, 0x60, 0x00, 0x0A, 0x00, 0x00, 0x00]
    );
    assert_eq!(
        dl(0x6040, 0, &[0x0F, 0x00]),
        [0x2B, 0x40, 0x60, 0x00, 0x0F, 0x00, 0x00, 0x00]
    );
    assert_eq!(
        dl(0x2000, 3, &[1, 2, 3]),
        [0x27, 0x00, 0x20, 0x03, 0x01, 0x02, 0x03, 0x00]
    );
    assert_eq!(
        dl(0x1800, 1, &0xC000_0181u32.to_le_bytes()),
        [0x23, 0x00, 0x18, 0x01, 0x81, 0x01, 0x00, 0xC0]
    );
    assert_eq!(
        resp(SdoResponse::InitiateDownload {
            index: 0x6040,
            subindex: 0
        }),
        [0x60, 0x40, 0x60, 0x00, 0x00, 0x00, 0x00, 0x00]
    );
    assert_eq!(
        req(SdoRequest::InitiateUpload {
            index: 0x6041,
            subindex: 0
        }),
        [0x40, 0x41, 0x60, 0x00, 0x00, 0x00, 0x00, 0x00]
    );
    let up = |index, subindex, data: &[u8]| {
        resp(SdoResponse::InitiateUpload {
            index,
            subindex,
            initiate: Initiate::Expedited(data.to_vec()),
        })
    };
    assert_eq!(
        up(0x6041, 0, &[0x37, 0x02]),
        [0x4B, 0x41, 0x60, 0x00, 0x37, 0x02, 0x00, 0x00]
    );
    assert_eq!(
        up(0x1000, 0, &[0x92, 0x01, 0x02, 0x00]),
        [0x43, 0x00, 0x10, 0x00, 0x92, 0x01, 0x02, 0x00]
    );
    assert_eq!(
        up(0x6061, 0, &[0x0A]),
        [0x4F, 0x61, 0x60, 0x00, 0x0A, 0x00, 0x00, 0x00]
    );
    // Expedited without size indication: the whole data field.
    assert_eq!(
        SdoResponse::decode(&[0x42, 0x00, 0x10, 0x00, 1, 2, 3, 4]).unwrap(),
        SdoResponse::InitiateUpload {
            index: 0x1000,
            subindex: 0,
            initiate: Initiate::Expedited(vec![1, 2, 3, 4])
        }
    );
    assert_eq!(
        quick_stop_frame(n(5)).data(),
        &[0x2B, 0x40, 0x60, 0x00, 0x02, 0x00, 0x00, 0x00]
    );
    assert_eq!(quick_stop_frame(n(5)).standard_id(), Some(0x605));
}

#[test]
fn sdo_segmented_download_and_upload() {
    // Download of 10 bytes to 0x1F50:01: initiate with size, 7 + 3 bytes in two segments.
    assert_eq!(
        req(SdoRequest::InitiateDownload {
            index: 0x1F50,
            subindex: 1,
            initiate: Initiate::Segmented { size: Some(10) }
        }),
        [0x21, 0x50, 0x1F, 0x01, 0x0A, 0x00, 0x00, 0x00]
    );
    assert_eq!(
        req(SdoRequest::DownloadSegment {
            toggle: false,
            data: vec![0, 1, 2, 3, 4, 5, 6],
            last: false
        }),
        [0x00, 0, 1, 2, 3, 4, 5, 6]
    );
    assert_eq!(
        req(SdoRequest::DownloadSegment {
            toggle: true,
            data: vec![7, 8, 9],
            last: true
        }),
        [0x19, 7, 8, 9, 0, 0, 0, 0]
    );
    assert_eq!(
        resp(SdoResponse::DownloadSegment { toggle: false }),
        [0x20, 0, 0, 0, 0, 0, 0, 0]
    );
    assert_eq!(
        resp(SdoResponse::DownloadSegment { toggle: true }),
        [0x30, 0, 0, 0, 0, 0, 0, 0]
    );
    // Upload of "EPOS4 (simulated)" (17 bytes) from 0x1008.
    assert_eq!(
        resp(SdoResponse::InitiateUpload {
            index: 0x1008,
            subindex: 0,
            initiate: Initiate::Segmented { size: Some(17) }
        }),
        [0x41, 0x08, 0x10, 0x00, 0x11, 0x00, 0x00, 0x00]
    );
    assert_eq!(
        req(SdoRequest::UploadSegment { toggle: false }),
        [0x60, 0, 0, 0, 0, 0, 0, 0]
    );
    assert_eq!(
        req(SdoRequest::UploadSegment { toggle: true }),
        [0x70, 0, 0, 0, 0, 0, 0, 0]
    );
    assert_eq!(
        resp(SdoResponse::UploadSegment {
            toggle: false,
            data: b"EPOS4 (".to_vec(),
            last: false
        }),
        [0x00, 0x45, 0x50, 0x4F, 0x53, 0x34, 0x20, 0x28]
    );
    assert_eq!(
        resp(SdoResponse::UploadSegment {
            toggle: true,
            data: b"simulat".to_vec(),
            last: false
        }),
        [0x10, 0x73, 0x69, 0x6D, 0x75, 0x6C, 0x61, 0x74]
    );
    assert_eq!(
        resp(SdoResponse::UploadSegment {
            toggle: false,
            data: b"ed)".to_vec(),
            last: true
        }),
        [0x09, 0x65, 0x64, 0x29, 0x00, 0x00, 0x00, 0x00]
    );
}

#[test]
fn sdo_abort_frames_and_codes() {
    let abort = SdoResponse::Abort {
        index: 0x2222,
        subindex: 0,
        code: SdoAbortCode::NO_OBJECT,
    };
    assert_eq!(
        resp(abort),
        [0x80, 0x22, 0x22, 0x00, 0x00, 0x00, 0x02, 0x06]
    );
    assert_eq!(
        req(SdoRequest::Abort {
            index: 0x6040,
            subindex: 0,
            code: SdoAbortCode::TIMED_OUT
        }),
        [0x80, 0x40, 0x60, 0x00, 0x00, 0x00, 0x04, 0x05]
    );
    assert_eq!(
        SdoAbortCode(0x0609_0011).description(),
        "sub-index does not exist"
    );
    assert_eq!(
        SdoAbortCode(0x0601_0002).description(),
        "attempt to write a read-only object"
    );
    assert_eq!(
        SdoAbortCode(0x1234_5678).description(),
        "unknown abort code"
    );
    assert!(
        SdoAbortCode::NO_OBJECT
            .to_string()
            .starts_with("0x06020000")
    );
    assert_eq!(
        SdoRequest::decode(&[0x40, 0, 0]),
        Err(SdoFrameError::WrongLength(3))
    );
    // Block download (ccs 6) is not supported.
    assert_eq!(
        SdoRequest::decode(&[0xC0, 0, 0, 0, 0, 0, 0, 0]),
        Err(SdoFrameError::UnknownCommand(0xC0))
    );
    assert!(
        SdoRequest::InitiateDownload {
            index: 0,
            subindex: 0,
            initiate: Initiate::Expedited(vec![0; 5])
        }
        .encode()
        .is_err()
    );
}

#[test]
fn pdo_mapping_entries_sequence_and_payload() {
    assert_eq!(MappedObject::new(0x6064, 0, 32).entry(), 0x6064_0020);
    assert_eq!(
        MappedObject::from_entry(0x6041_0010),
        MappedObject::new(0x6041, 0, 16)
    );
    assert!(
        PdoMapping::new(vec![MappedObject::new(0x6064, 0, 32); 3]).is_err(),
        "96 bits"
    );
    assert!(
        PdoMapping::new(vec![MappedObject::new(0x6064, 0, 12)]).is_err(),
        "not whole bytes"
    );

    let config = PdoConfig::synchronous(
        PdoDirection::Transmit,
        PdoNumber::FIRST,
        n(1),
        tpdo1_mapping(),
    );
    let frames: Vec<Vec<u8>> = config
        .sdo_writes()
        .into_iter()
        .map(|w| {
            req(SdoRequest::InitiateDownload {
                index: w.index,
                subindex: w.subindex,
                initiate: Initiate::Expedited(w.data),
            })
        })
        .collect();
    let expected: Vec<Vec<u8>> = vec![
        vec![0x23, 0x00, 0x18, 0x01, 0x81, 0x01, 0x00, 0xC0], // COB-ID 0x181, invalid, no RTR
        vec![0x2F, 0x00, 0x18, 0x02, 0x01, 0x00, 0x00, 0x00], // synchronous, every SYNC
        vec![0x2F, 0x00, 0x1A, 0x00, 0x00, 0x00, 0x00, 0x00], // clear mapping
        vec![0x23, 0x00, 0x1A, 0x01, 0x10, 0x00, 0x41, 0x60], // 0x6041:00, 16 bit
        vec![0x23, 0x00, 0x1A, 0x02, 0x20, 0x00, 0x64, 0x60], // 0x6064:00, 32 bit
        vec![0x23, 0x00, 0x1A, 0x03, 0x10, 0x00, 0x77, 0x60], // 0x6077:00, 16 bit
        vec![0x2F, 0x00, 0x1A, 0x00, 0x03, 0x00, 0x00, 0x00], // three objects
        vec![0x23, 0x00, 0x18, 0x01, 0x81, 0x01, 0x00, 0x40], // valid
    ];
    assert_eq!(frames, expected);
    let rpdo = disable_write(PdoDirection::Receive, PdoNumber::SECOND, n(1));
    assert_eq!(
        (rpdo.index, rpdo.subindex, rpdo.data),
        (0x1401, 1, vec![0x01, 0x03, 0x00, 0x80])
    );

    // Payload: statusword 0x0237, position 0x00012345, torque −5 ‰.
    let mapping = tpdo1_mapping();
    let payload = mapping.pack(|o| match o.index {
        0x6041 => 0x0237u16.to_le_bytes().to_vec(),
        0x6064 => 0x0001_2345i32.to_le_bytes().to_vec(),
        _ => (-5i16).to_le_bytes().to_vec(),
    });
    assert_eq!(payload, [0x37, 0x02, 0x45, 0x23, 0x01, 0x00, 0xFB, 0xFF]);
    assert_eq!(mapping.locate(0x6064, 0), Some((2, 4)));
    let parts = mapping.unpack(&payload).unwrap();
    assert_eq!(parts[2].1, &[0xFB, 0xFF]);
    assert!(mapping.unpack(&payload[..7]).is_err());
}

/// The rule client and server share: expedited for 1..=4 bytes, segmented with the size
/// otherwise (zero bytes too), in segments of at most 7 bytes, a zero-length value being one
/// empty last segment.
#[test]
fn values_are_initiated_and_segmented_alike_in_both_directions() {
    let bytes: Vec<u8> = (0..15).collect();
    assert_eq!(
        initiate_for(&bytes[..4]),
        Ok(Initiate::Expedited(bytes[..4].to_vec()))
    );
    for len in [0, 5, 15] {
        assert_eq!(
            initiate_for(&bytes[..len]),
            Ok(Initiate::Segmented {
                size: Some(len as u32)
            }),
            "{len} bytes"
        );
    }
    assert_eq!(segment_at(&[], 0), (&[][..], true));
    assert_eq!(segment_at(&bytes, 0), (&bytes[..7], false));
    assert_eq!(segment_at(&bytes, 7), (&bytes[7..14], false));
    assert_eq!(segment_at(&bytes, 14), (&bytes[14..], true));
    assert_eq!(segment_at(&bytes[..14], 7), (&bytes[7..14], true));
}
