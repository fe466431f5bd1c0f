//! The SDO server of a simulated node: expedited and segmented upload and download over one
//! channel, toggle checking, and aborts. Block transfer is answered with "command specifier
//! not valid". A new initiate request while a transfer is open abandons the open transfer, as
//! the client has evidently given up on it.

use crate::canopen::sdo::{
    EXPEDITED_DATA, Initiate, SEGMENT_DATA, SdoAbortCode, SdoRequest, SdoResponse,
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
    pub fn handle(&mut self, payload: &[u8], od: &mut dyn ObjectAccess) -> Option<SdoResponse> {
        let request = match SdoRequest::decode(payload) {
            Ok(r) => r,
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
                self.transfer = Transfer::Idle;
                return Some(abort(index, subindex, SdoAbortCode::INVALID_COMMAND));
            }
        };
        match request {
            SdoRequest::Abort { .. } => {
                self.transfer = Transfer::Idle;
                None
            }
            SdoRequest::InitiateDownload {
                index,
                subindex,
                initiate,
            } => {
                self.transfer = Transfer::Idle;
                match initiate {
                    Initiate::Expedited(data) => Some(match od.write(index, subindex, &data) {
                        Ok(()) => SdoResponse::InitiateDownload { index, subindex },
                        Err(code) => abort(index, subindex, code),
                    }),
                    Initiate::Segmented { size } => {
                        if let Err(code) = od.check_write(index, subindex, size.map(|s| s as usize))
                        {
                            return Some(abort(index, subindex, code));
                        }
                        self.transfer = Transfer::Download {
                            index,
                            subindex,
                            size,
                            buffer: Vec::new(),
                            toggle: false,
                        };
                        Some(SdoResponse::InitiateDownload { index, subindex })
                    }
                }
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
                    self.transfer = Transfer::Idle;
                    return Some(abort(0, 0, SdoAbortCode::INVALID_COMMAND));
                };
                let (index, subindex) = (*index, *subindex);
                if toggle != *expected {
                    self.transfer = Transfer::Idle;
                    return Some(abort(index, subindex, SdoAbortCode::TOGGLE_NOT_ALTERNATED));
                }
                buffer.extend_from_slice(&data);
                if let Some(size) = size
                    && buffer.len() > *size as usize
                {
                    self.transfer = Transfer::Idle;
                    return Some(abort(index, subindex, SdoAbortCode::LENGTH_TOO_HIGH));
                }
                *expected = !*expected;
                if !last {
                    return Some(SdoResponse::DownloadSegment { toggle });
                }
                let value = std::mem::take(buffer);
                let announced = *size;
                self.transfer = Transfer::Idle;
                if let Some(size) = announced
                    && value.len() != size as usize
                {
                    return Some(abort(index, subindex, SdoAbortCode::LENGTH_MISMATCH));
                }
                Some(match od.write(index, subindex, &value) {
                    Ok(()) => SdoResponse::DownloadSegment { toggle },
                    Err(code) => abort(index, subindex, code),
                })
            }
            SdoRequest::InitiateUpload { index, subindex } => {
                self.transfer = Transfer::Idle;
                let data = match od.read(index, subindex) {
                    Ok(d) => d,
                    Err(code) => return Some(abort(index, subindex, code)),
                };
                if !data.is_empty() && data.len() <= EXPEDITED_DATA {
                    return Some(SdoResponse::InitiateUpload {
                        index,
                        subindex,
                        initiate: Initiate::Expedited(data),
                    });
                }
                let size = data.len() as u32;
                self.transfer = Transfer::Upload {
                    index,
                    subindex,
                    data,
                    sent: 0,
                    toggle: false,
                };
                Some(SdoResponse::InitiateUpload {
                    index,
                    subindex,
                    initiate: Initiate::Segmented { size: Some(size) },
                })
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
                    self.transfer = Transfer::Idle;
                    return Some(abort(0, 0, SdoAbortCode::INVALID_COMMAND));
                };
                let (index, subindex) = (*index, *subindex);
                if toggle != *expected {
                    self.transfer = Transfer::Idle;
                    return Some(abort(index, subindex, SdoAbortCode::TOGGLE_NOT_ALTERNATED));
                }
                let end = (*sent + SEGMENT_DATA).min(data.len());
                let chunk = data[*sent..end].to_vec();
                *sent = end;
                *expected = !*expected;
                let last = end == data.len();
                if last {
                    self.transfer = Transfer::Idle;
                }
                Some(SdoResponse::UploadSegment {
                    toggle,
                    data: chunk,
                    last,
                })
            }
        }
    }
}
