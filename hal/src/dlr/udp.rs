//! The std UDP transport of the hand driver: a non-blocking socket bound
//! locally, sending to the controller box.

use super::{DatagramTransport, TransportError};
use std::net::{SocketAddr, UdpSocket};

/// A UDP link to the hand's controller.
#[derive(Debug)]
pub struct UdpTransport {
    socket: UdpSocket,
    peer: SocketAddr,
}

impl UdpTransport {
    /// Binds `local` (port 0 for any) and sends to `peer`.
    pub fn bind(local: SocketAddr, peer: SocketAddr) -> std::io::Result<UdpTransport> {
        let socket = UdpSocket::bind(local)?;
        socket.set_nonblocking(true)?;
        Ok(UdpTransport { socket, peer })
    }

    /// The bound local address.
    pub fn local_addr(&self) -> std::io::Result<SocketAddr> {
        self.socket.local_addr()
    }
}

impl DatagramTransport for UdpTransport {
    fn send(&mut self, datagram: &[u8]) -> Result<(), TransportError> {
        match self.socket.send_to(datagram, self.peer) {
            Ok(_) => Ok(()),
            // A full send buffer drops this cycle's command; the next goes out.
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => Ok(()),
            Err(e) => {
                log::warn!("dlr: send failed: {e}");
                Err(TransportError::Io)
            }
        }
    }

    fn try_recv(&mut self, buf: &mut [u8]) -> Result<Option<usize>, TransportError> {
        loop {
            match self.socket.recv_from(buf) {
                // Datagrams from anyone but the controller are not feedback.
                Ok((n, from)) if from == self.peer => return Ok(Some(n)),
                Ok(_) => continue,
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => return Ok(None),
                // ICMP port-unreachable from an earlier send (Linux reports it
                // here): the controller is not listening yet; not fatal.
                Err(e) if e.kind() == std::io::ErrorKind::ConnectionRefused => return Ok(None),
                Err(e) => {
                    log::warn!("dlr: receive failed: {e}");
                    return Err(TransportError::Io);
                }
            }
        }
    }
}
