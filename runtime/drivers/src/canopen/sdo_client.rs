//! The SDO client: reads and writes one object of one node's dictionary over a `CanBus`,
//! expedited when the value fits in four bytes, segmented otherwise, with a timeout on every
//! response. Frames that are not this node's SDO responses (PDOs, heartbeats, EMCY of anyone)
//! are handed to the caller's `other` callback (with their arrival time) as they arrive, so a driver waiting for an SDO
//! keeps watching its node.
//!
//! On a timeout or a protocol violation the client sends an abort to the server (CiA 301), so
//! the server does not stay in a half-finished transfer.

use super::cob::{self, NodeId};
use super::sdo::{Initiate, SdoAbortCode, SdoRequest, SdoResponse, initiate_for, segment_at};
use crate::can::{BusError, CanBus, CanFrame};
use alloc::format;
use alloc::string::{String, ToString};
use alloc::vec::Vec;
use core::time::Duration;

/// Largest value an upload accepts (guards against a server that never sets the last bit).
pub const MAX_UPLOAD: usize = 4096;

/// An SDO transfer that did not complete.
#[derive(Debug, thiserror::Error)]
pub enum SdoError {
    #[error("SDO {index:#06x}:{subindex:02x} on {node}: bus error: {source}")]
    Bus {
        node: NodeId,
        index: u16,
        subindex: u8,
        #[source]
        source: BusError,
    },
    #[error("SDO {index:#06x}:{subindex:02x} on {node}: no response within {timeout:?}")]
    Timeout {
        node: NodeId,
        index: u16,
        subindex: u8,
        timeout: Duration,
    },
    #[error("SDO {index:#06x}:{subindex:02x} on {node}: aborted by the server: {code}")]
    Aborted {
        node: NodeId,
        index: u16,
        subindex: u8,
        code: SdoAbortCode,
    },
    #[error("SDO {index:#06x}:{subindex:02x} on {node}: protocol error: {what}")]
    Protocol {
        node: NodeId,
        index: u16,
        subindex: u8,
        what: String,
    },
}

impl SdoError {
    /// The abort code if the server aborted.
    pub fn abort_code(&self) -> Option<SdoAbortCode> {
        match self {
            SdoError::Aborted { code, .. } => Some(*code),
            _ => None,
        }
    }
}

/// SDO client for one server node (default SDO channel 0x600/0x580 + node id).
#[derive(Debug, Clone)]
pub struct SdoClient {
    node: NodeId,
    timeout: Duration,
}

struct Transfer<'a, B: CanBus> {
    node: NodeId,
    index: u16,
    subindex: u8,
    timeout: Duration,
    bus: &'a mut B,
    other: &'a mut dyn FnMut(&CanFrame, Duration),
}

impl<B: CanBus> Transfer<'_, B> {
    fn bus_error(&self, source: BusError) -> SdoError {
        SdoError::Bus {
            node: self.node,
            index: self.index,
            subindex: self.subindex,
            source,
        }
    }

    fn protocol(&mut self, what: String, code: SdoAbortCode) -> SdoError {
        self.abort(code);
        SdoError::Protocol {
            node: self.node,
            index: self.index,
            subindex: self.subindex,
            what,
        }
    }

    fn abort(&mut self, code: SdoAbortCode) {
        let request = SdoRequest::Abort {
            index: self.index,
            subindex: self.subindex,
            code,
        };
        // Best effort: the transfer has failed already; a failing abort changes nothing.
        if let Ok(bytes) = request.encode()
            && let Ok(frame) = CanFrame::standard(cob::sdo_rx(self.node), &bytes)
        {
            let _ = self.bus.send(&frame);
        }
    }

    fn send(&mut self, request: &SdoRequest) -> Result<(), SdoError> {
        let bytes = request.encode().map_err(|e| SdoError::Protocol {
            node: self.node,
            index: self.index,
            subindex: self.subindex,
            what: e.to_string(),
        })?;
        let frame =
            CanFrame::standard(cob::sdo_rx(self.node), &bytes).map_err(|e| SdoError::Protocol {
                node: self.node,
                index: self.index,
                subindex: self.subindex,
                what: e.to_string(),
            })?;
        self.bus.send(&frame).map_err(|e| self.bus_error(e))
    }

    /// Waits for the next response of this server; `initiate` responses must name our object.
    fn response(&mut self, initiate: bool) -> Result<SdoResponse, SdoError> {
        let deadline = self.bus.now() + self.timeout;
        let response_id = cob::sdo_tx(self.node);
        loop {
            let now = self.bus.now();
            if now >= deadline {
                self.abort(SdoAbortCode::TIMED_OUT);
                return Err(SdoError::Timeout {
                    node: self.node,
                    index: self.index,
                    subindex: self.subindex,
                    timeout: self.timeout,
                });
            }
            let frame = match self.bus.receive(deadline - now) {
                Ok(Some(frame)) => frame,
                Ok(None) => continue,
                Err(e) => return Err(self.bus_error(e)),
            };
            if frame.standard_id() != Some(response_id) {
                let now = self.bus.now();
                (self.other)(&frame, now);
                continue;
            }
            let response = match SdoResponse::decode(embedded_can::Frame::data(&frame)) {
                Ok(r) => r,
                Err(e) => return Err(self.protocol(e.to_string(), SdoAbortCode::INVALID_COMMAND)),
            };
            match &response {
                SdoResponse::Abort {
                    index,
                    subindex,
                    code,
                } if (*index, *subindex) == (self.index, self.subindex) || !initiate => {
                    return Err(SdoError::Aborted {
                        node: self.node,
                        index: self.index,
                        subindex: self.subindex,
                        code: *code,
                    });
                }
                SdoResponse::Abort { .. } => continue, // a late abort of an earlier transfer
                SdoResponse::InitiateDownload { index, subindex }
                | SdoResponse::InitiateUpload {
                    index, subindex, ..
                } if (*index, *subindex) != (self.index, self.subindex) => {
                    continue; // a late answer to an earlier, timed-out request
                }
                _ => return Ok(response),
            }
        }
    }
}

impl SdoClient {
    pub fn new(node: NodeId, timeout: Duration) -> Self {
        SdoClient { node, timeout }
    }

    pub fn node(&self) -> NodeId {
        self.node
    }

    pub fn timeout(&self) -> Duration {
        self.timeout
    }

    /// Writes `data` to `index:subindex` (expedited for 1..=4 bytes, segmented otherwise).
    pub fn download<B: CanBus>(
        &self,
        bus: &mut B,
        index: u16,
        subindex: u8,
        data: &[u8],
        other: &mut dyn FnMut(&CanFrame, Duration),
    ) -> Result<(), SdoError> {
        let mut t = Transfer {
            node: self.node,
            index,
            subindex,
            timeout: self.timeout,
            bus,
            other,
        };
        let initiate = initiate_for(data).map_err(|e| SdoError::Protocol {
            node: self.node,
            index,
            subindex,
            what: e.to_string(),
        })?;
        let expedited = matches!(initiate, Initiate::Expedited(_));
        t.send(&SdoRequest::InitiateDownload {
            index,
            subindex,
            initiate,
        })?;
        match t.response(true)? {
            SdoResponse::InitiateDownload { .. } => {}
            other => {
                return Err(t.protocol(
                    format!("expected initiate-download response, got {other:?}"),
                    SdoAbortCode::INVALID_COMMAND,
                ));
            }
        }
        if expedited {
            return Ok(());
        }
        let (mut sent, mut toggle) = (0, false);
        loop {
            let (chunk, last) = segment_at(data, sent);
            t.send(&SdoRequest::DownloadSegment {
                toggle,
                data: chunk.to_vec(),
                last,
            })?;
            expect_download_ack(&mut t, toggle)?;
            if last {
                return Ok(());
            }
            sent += chunk.len();
            toggle = !toggle;
        }
    }

    /// Reads `index:subindex` (the server chooses expedited or segmented).
    pub fn upload<B: CanBus>(
        &self,
        bus: &mut B,
        index: u16,
        subindex: u8,
        other: &mut dyn FnMut(&CanFrame, Duration),
    ) -> Result<Vec<u8>, SdoError> {
        let mut t = Transfer {
            node: self.node,
            index,
            subindex,
            timeout: self.timeout,
            bus,
            other,
        };
        t.send(&SdoRequest::InitiateUpload { index, subindex })?;
        let size = match t.response(true)? {
            SdoResponse::InitiateUpload {
                initiate: Initiate::Expedited(data),
                ..
            } => return Ok(data),
            SdoResponse::InitiateUpload {
                initiate: Initiate::Segmented { size },
                ..
            } => size,
            other => {
                return Err(t.protocol(
                    format!("expected initiate-upload response, got {other:?}"),
                    SdoAbortCode::INVALID_COMMAND,
                ));
            }
        };
        if let Some(size) = size
            && size as usize > MAX_UPLOAD
        {
            return Err(t.protocol(
                format!("server announced {size} bytes, more than the {MAX_UPLOAD} accepted"),
                SdoAbortCode::OUT_OF_MEMORY,
            ));
        }
        let mut value = Vec::new();
        let mut toggle = false;
        loop {
            t.send(&SdoRequest::UploadSegment { toggle })?;
            match t.response(false)? {
                SdoResponse::UploadSegment {
                    toggle: got,
                    data,
                    last,
                } => {
                    if got != toggle {
                        return Err(t.protocol(
                            format!(
                                "segment toggle {} where {} was expected",
                                u8::from(got),
                                u8::from(toggle)
                            ),
                            SdoAbortCode::TOGGLE_NOT_ALTERNATED,
                        ));
                    }
                    value.extend_from_slice(&data);
                    if value.len() > MAX_UPLOAD {
                        return Err(t.protocol(
                            format!("value longer than the {MAX_UPLOAD} bytes accepted"),
                            SdoAbortCode::OUT_OF_MEMORY,
                        ));
                    }
                    if last {
                        break;
                    }
                    toggle = !toggle;
                }
                other => {
                    return Err(t.protocol(
                        format!("expected upload segment, got {other:?}"),
                        SdoAbortCode::INVALID_COMMAND,
                    ));
                }
            }
        }
        if let Some(size) = size
            && value.len() != size as usize
        {
            return Err(t.protocol(
                format!("server announced {size} bytes but sent {}", value.len()),
                SdoAbortCode::LENGTH_MISMATCH,
            ));
        }
        Ok(value)
    }
}

fn expect_download_ack<B: CanBus>(t: &mut Transfer<'_, B>, toggle: bool) -> Result<(), SdoError> {
    match t.response(false)? {
        SdoResponse::DownloadSegment { toggle: got } if got == toggle => Ok(()),
        SdoResponse::DownloadSegment { .. } => Err(t.protocol(
            "download segment acknowledged with the wrong toggle".into(),
            SdoAbortCode::TOGGLE_NOT_ALTERNATED,
        )),
        other => Err(t.protocol(
            format!("expected download segment response, got {other:?}"),
            SdoAbortCode::INVALID_COMMAND,
        )),
    }
}
