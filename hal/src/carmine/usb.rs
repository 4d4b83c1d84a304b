//! The Carmine's USB transport (feature `usb`): libusb through `rusb`.
//!
//! Facts from OpenNI2's PS1080 driver: PrimeSense devices have vendor id
//! `0x1D27`; OpenNI2 accepts product ids `0x0500`, `0x0600` and `0x0601`
//! (the Carmine 1.08/1.09 family and its relatives; which id a given unit
//! reports could not be checked here, so all three are matched by default).
//! On firmware 3.0 and later depth arrives on endpoint `0x81` (bulk or
//! isochronous, by the interface's alternate setting); control commands are
//! vendor control transfers (request 0) carrying a host-protocol packet:
//! magic `0x4D47`, size in 16-bit words, opcode, id, then the arguments,
//! all little-endian.
//!
//! What this transport does: find the device, claim interface 0, select the
//! configured alternate setting (the bulk one — rusb cannot do isochronous
//! transfers), send the configured `SetParam` commands that start the depth
//! stream, then read the endpoint with a short timeout so
//! [`PacketSource::poll_read`] returns promptly. The parameter ids and values
//! that select format, resolution and frame rate depend on the firmware and
//! are configuration ([`UsbConfig::start_params`]); none has been tried on a
//! device from this code.

use super::{PacketSource, SourceError};
use core::time::Duration;
use rusb::UsbContext;

/// PrimeSense's USB vendor id.
pub const PRIMESENSE_VID: u16 = 0x1D27;
/// The PS1080 product ids OpenNI2 accepts.
pub const PS1080_PIDS: [u16; 3] = [0x0500, 0x0600, 0x0601];
/// The host-protocol magic.
pub const HOST_MAGIC: u16 = 0x4D47;
/// The `SetParam` opcode of firmware 3.0 and later.
pub const OPCODE_SET_PARAM: u16 = 3;

/// Configuration of the USB transport.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct UsbConfig {
    /// Vendor id to match.
    pub vendor_id: u16,
    /// Product ids to match.
    pub product_ids: std::vec::Vec<u16>,
    /// Interface to claim.
    pub interface: u8,
    /// Alternate setting to select (`None`: leave as is).
    pub alt_setting: Option<u8>,
    /// The depth endpoint.
    pub endpoint: u8,
    /// `(param, value)` `SetParam` commands sent after opening, in order.
    pub start_params: std::vec::Vec<(u16, u16)>,
    /// Read timeout of one `poll_read`.
    pub read_timeout: Duration,
}

impl Default for UsbConfig {
    fn default() -> Self {
        UsbConfig {
            vendor_id: PRIMESENSE_VID,
            product_ids: PS1080_PIDS.to_vec(),
            interface: 0,
            alt_setting: None,
            endpoint: 0x81,
            start_params: std::vec::Vec::new(),
            read_timeout: Duration::from_millis(2),
        }
    }
}

/// Why the device could not be opened.
#[derive(Debug)]
pub enum UsbOpenError {
    /// No device with a matching vendor/product id.
    NotFound,
    /// libusb failed.
    Usb(rusb::Error),
}

impl core::fmt::Display for UsbOpenError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            UsbOpenError::NotFound => f.write_str("no PrimeSense PS1080 device found"),
            UsbOpenError::Usb(e) => write!(f, "libusb: {e}"),
        }
    }
}

impl std::error::Error for UsbOpenError {}

impl From<rusb::Error> for UsbOpenError {
    fn from(e: rusb::Error) -> Self {
        UsbOpenError::Usb(e)
    }
}

/// An open PS1080 depth endpoint.
pub struct UsbSource {
    handle: rusb::DeviceHandle<rusb::Context>,
    config: UsbConfig,
    command_id: u16,
}

/// A host-protocol packet: header and 16-bit arguments, little-endian.
pub fn host_command(opcode: u16, id: u16, args: &[u16], out: &mut [u8]) -> Option<usize> {
    let len = 8 + 2 * args.len();
    let dst = out.get_mut(..len)?;
    dst[0..2].copy_from_slice(&HOST_MAGIC.to_le_bytes());
    dst[2..4].copy_from_slice(&(args.len() as u16).to_le_bytes());
    dst[4..6].copy_from_slice(&opcode.to_le_bytes());
    dst[6..8].copy_from_slice(&id.to_le_bytes());
    for (i, a) in args.iter().enumerate() {
        dst[8 + 2 * i..10 + 2 * i].copy_from_slice(&a.to_le_bytes());
    }
    Some(len)
}

impl UsbSource {
    /// Finds and opens the first matching device.
    pub fn open(config: UsbConfig) -> Result<UsbSource, UsbOpenError> {
        let ctx = rusb::Context::new()?;
        for dev in ctx.devices()?.iter() {
            let Ok(desc) = dev.device_descriptor() else {
                continue;
            };
            if desc.vendor_id() != config.vendor_id
                || !config.product_ids.contains(&desc.product_id())
            {
                continue;
            }
            let handle = dev.open()?;
            // Not every platform supports detaching; ignore where it does not.
            let _ = handle.set_auto_detach_kernel_driver(true);
            handle.claim_interface(config.interface)?;
            if let Some(alt) = config.alt_setting {
                handle.set_alternate_setting(config.interface, alt)?;
            }
            let mut src = UsbSource {
                handle,
                config,
                command_id: 0,
            };
            let params = src.config.start_params.clone();
            for (p, v) in params {
                src.set_param(p, v)?;
            }
            log::info!(
                "carmine: opened {:04x}:{:04x}, depth endpoint {:#04x}",
                desc.vendor_id(),
                desc.product_id(),
                src.config.endpoint
            );
            return Ok(src);
        }
        Err(UsbOpenError::NotFound)
    }

    /// Sends one `SetParam` command and reads the reply.
    pub fn set_param(&mut self, param: u16, value: u16) -> Result<(), rusb::Error> {
        let mut pkt = [0u8; 12];
        let n = host_command(OPCODE_SET_PARAM, self.command_id, &[param, value], &mut pkt)
            .ok_or(rusb::Error::Overflow)?;
        self.command_id = self.command_id.wrapping_add(1);
        let out = rusb::request_type(
            rusb::Direction::Out,
            rusb::RequestType::Vendor,
            rusb::Recipient::Device,
        );
        let inn = rusb::request_type(
            rusb::Direction::In,
            rusb::RequestType::Vendor,
            rusb::Recipient::Device,
        );
        let timeout = Duration::from_secs(1);
        self.handle
            .write_control(out, 0, 0, 0, &pkt[..n], timeout)?;
        let mut reply = [0u8; 64];
        self.handle
            .read_control(inn, 0, 0, 0, &mut reply, timeout)?;
        Ok(())
    }
}

impl PacketSource for UsbSource {
    fn poll_read(&mut self, buf: &mut [u8]) -> Result<usize, SourceError> {
        match self
            .handle
            .read_bulk(self.config.endpoint, buf, self.config.read_timeout)
        {
            Ok(n) => Ok(n),
            Err(rusb::Error::Timeout) | Err(rusb::Error::Interrupted) => Ok(0),
            Err(rusb::Error::NoDevice) | Err(rusb::Error::NotFound) => {
                Err(SourceError::Disconnected)
            }
            Err(e) => {
                log::warn!("carmine: bulk read failed: {e}");
                Err(SourceError::Io)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn host_command_layout() {
        let mut b = [0u8; 16];
        let n = host_command(OPCODE_SET_PARAM, 7, &[0x0102, 0x0304], &mut b).unwrap();
        assert_eq!(
            &b[..n],
            &[0x47, 0x4D, 2, 0, 3, 0, 7, 0, 0x02, 0x01, 0x04, 0x03]
        );
        assert!(host_command(3, 0, &[1, 2, 3], &mut b[..9]).is_none());
    }
}
