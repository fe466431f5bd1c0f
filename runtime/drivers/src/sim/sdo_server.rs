//! The SDO server of a simulated node: expedited and segmented upload and download over one
//! channel, toggle checking, and aborts. Block transfer is answered with "command specifier
//! not valid". A new initiate request while a transfer is open abandons the open transfer, as
//! the client has evidently given up on it.

use crate::canopen::sdo::{
    Initiate, SdoAbortCode, SdoRequest, SdoResponse, initiate_for, segment_at,
};

/// What the server reads from and writes to: the node's dictionary plus its meaning.
pub trait ObjectAccess {
    fn read(&mut self, index: u16, subindex: u8) -> Result<Vec<u8>, SdoAbortCode>;
    /// Checked before a segmented download starts (`len` is the announced size).
    fn check_write(
        &mut self,
        index: u16,
        subindex: u8,
        len: Option<usize>,
    ) -> Result<(), SdoAbortCode>;
    fn write(&mut self, index: u16, subindex: u8, data: &[u8]) -> Result<(), SdoAbortCode>;
}

#[derive(Debug, Clone, Default)]
enum Transfer {
    #[default]
    Idle,
    Download {
        index: u16,
        subindex: u8,
        size: Option<u32>,
        buffer: Vec<u8>,
        toggle: bool,
    },
    Upload {
        index: u16,
        subindex: u8,
        data: Vec<u8>,
        sent: usize,
        toggle: bool,
    },
}

/// One SDO server channel.
#[derive(Debug, Clone, Default)]
pub struct SdoServer {
    transfer: Transfer,
}

fn abort(index: u16, subindex: u8, code: SdoAbortCode) -> SdoResponse {
    SdoResponse::Abort {
        index,
        subindex,
        code,
    }
}

impl SdoServer {
    pub fn new() -> Self {
        Self::default()
    }

    /// Whether a segmented transfer is open.
    pub fn busy(&self) -> bool {
        !matches!(self.transfer, Transfer::Idle)
    }

    /// Handles one request payload; `None` when no response is due (an abort from the client).
    /// Every abort the server sends ends the open transfer.
    pub fn handle(&mut self, payload: &[u8], od: &mut dyn ObjectAccess) -> Option<SdoResponse> {
        let response = match SdoRequest::decode(payload) {
            Ok(request) => self.respond(request, od),
            Err(_) => {
                let (index, subindex) = match self.transfer {
                    Transfer::Download {
                        index, subindex, ..
                    }
                    | Transfer::Upload {
                        index, subindex, ..
                    } => (index, subindex),
                    Transfer::Idle => (0, 0),
                };
                Err(abort(index, subindex, SdoAbortCode::INVALID_COMMAND))
            }
        };
        response.unwrap_or_else(|aborted| {
            self.transfer = Transfer::Idle;
            Some(aborted)
        })
    }

    /// The response to `request`, or the abort that ends the transfer.
    fn respond(
        &mut self,
        request: SdoRequest,
        od: &mut dyn ObjectAccess,
    ) -> Result<Option<SdoResponse>, SdoResponse> {
        match request {
            SdoRequest::Abort { .. } => {
                self.transfer = Transfer::Idle;
                Ok(None)
            }
            SdoRequest::InitiateDownload {
                index,
                subindex,
                initiate,
            } => {
                self.transfer = Transfer::Idle;
                let fail = |code| abort(index, subindex, code);
                match initiate {
                    Initiate::Expedited(data) => od.write(index, subindex, &data).map_err(fail)?,
                    Initiate::Segmented { size } => {
                        od.check_write(index, subindex, size.map(|s| s as usize))
                            .map_err(fail)?;
                        self.transfer = Transfer::Download {
                            index,
                            subindex,
                            size,
                            buffer: Vec::new(),
                            toggle: false,
                        };
                    }
                }
                Ok(Some(SdoResponse::InitiateDownload { index, subindex }))
            }
            SdoRequest::DownloadSegment { toggle, data, last } => {
                let Transfer::Download {
                    index,
                    subindex,
                    size,
                    buffer,
                    toggle: expected,
                } = &mut self.transfer
                else {
                    return Err(abort(0, 0, SdoAbortCode::INVALID_COMMAND));
                };
                let (index, subindex) = (*index, *subindex);
                let fail = |code| abort(index, subindex, code);
                check_toggle(toggle, expected).map_err(fail)?;
                buffer.extend_from_slice(&data);
                if let Some(size) = size
                    && buffer.len() > *size as usize
                {
                    return Err(fail(SdoAbortCode::LENGTH_TOO_HIGH));
                }
                if !last {
                    return Ok(Some(SdoResponse::DownloadSegment { toggle }));
                }
                let value = std::mem::take(buffer);
                let announced = *size;
                self.transfer = Transfer::Idle;
                if let Some(size) = announced
                    && value.len() != size as usize
                {
                    return Err(fail(SdoAbortCode::LENGTH_MISMATCH));
                }
                od.write(index, subindex, &value).map_err(fail)?;
                Ok(Some(SdoResponse::DownloadSegment { toggle }))
            }
            SdoRequest::InitiateUpload { index, subindex } => {
                self.transfer = Transfer::Idle;
                let fail = |code| abort(index, subindex, code);
                let data = od.read(index, subindex).map_err(fail)?;
                let initiate =
                    initiate_for(&data).map_err(|_| fail(SdoAbortCode::LENGTH_TOO_HIGH))?;
                if let Initiate::Segmented { .. } = initiate {
                    self.transfer = Transfer::Upload {
                        index,
                        subindex,
                        data,
                        sent: 0,
                        toggle: false,
                    };
                }
                Ok(Some(SdoResponse::InitiateUpload {
                    index,
                    subindex,
                    initiate,
                }))
            }
            SdoRequest::UploadSegment { toggle } => {
                let Transfer::Upload {
                    index,
                    subindex,
                    data,
                    sent,
                    toggle: expected,
                } = &mut self.transfer
                else {
                    return Err(abort(0, 0, SdoAbortCode::INVALID_COMMAND));
                };
                check_toggle(toggle, expected).map_err(|code| abort(*index, *subindex, code))?;
                let (chunk, last) = segment_at(data, *sent);
                let chunk = chunk.to_vec();
                *sent += chunk.len();
                if last {
                    self.transfer = Transfer::Idle;
                }
                Ok(Some(SdoResponse::UploadSegment {
                    toggle,
                    data: chunk,
                    last,
                }))
            }
        }
    }
}

/// A segment request's toggle against the one the transfer expects next, which it flips.
fn check_toggle(toggle: bool, expected: &mut bool) -> Result<(), SdoAbortCode> {
    if toggle != *expected {
        return Err(SdoAbortCode::TOGGLE_NOT_ALTERNATED);
    }
    *expected = !*expected;
    Ok(())
}
