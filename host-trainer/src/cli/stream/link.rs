//! The link to the device: a TCP connection (QEMU's `-serial tcp:…`, a serial-to-TCP bridge) or
//! a serial device, one request line out, one reply line back, reopened with backoff when it
//! drops.

use std::io::{self, BufRead, BufReader, ErrorKind, Read, Write};
use std::net::TcpStream;
use std::time::{Duration, Instant};

/// Where the device is: `tcp:HOST:PORT`, or a serial device path.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Port {
    /// `HOST:PORT` of a TCP server that carries the UART's bytes.
    Tcp(String),
    /// A serial device, e.g. `/dev/ttyUSB0`.
    Serial(String),
}

impl Port {
    /// Parses `--port`: `tcp:HOST:PORT`, else a serial device path.
    pub fn parse(s: &str) -> Result<Self, String> {
        let host_port = |addr: &str| {
            addr.rsplit_once(':').is_some_and(|(host, port)| !host.is_empty() && port.parse::<u16>().is_ok())
        };
        match s.strip_prefix("tcp:") {
            Some(addr) if host_port(addr) => Ok(Self::Tcp(addr.to_owned())),
            Some(_) => Err(format!("--port {s:?}: expected tcp:HOST:PORT, e.g. tcp:127.0.0.1:4444")),
            None if s.is_empty() => Err("--port is empty".to_owned()),
            None => Ok(Self::Serial(s.to_owned())),
        }
    }
}

impl std::fmt::Display for Port {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Tcp(addr) => write!(f, "tcp:{addr}"),
            Self::Serial(path) => f.write_str(path),
        }
    }
}

/// A byte stream whose reads can be given a deadline.
trait Transport: Read + Write + Send {
    /// Lets the next reads wait at most `timeout` for a byte.
    fn set_timeout(&mut self, timeout: Duration) -> io::Result<()>;
}

impl Transport for TcpStream {
    fn set_timeout(&mut self, timeout: Duration) -> io::Result<()> {
        self.set_read_timeout(Some(timeout.max(Duration::from_millis(1))))
    }
}

/// The open link, what went over it, and how to reopen it.
pub struct Link {
    port: Port,
    retries: u32,
    stream: BufReader<Box<dyn Transport>>,
    /// Bytes written, over every connection.
    pub sent: u64,
    /// Bytes read, over every connection.
    pub received: u64,
    /// Times the link was reopened after a failure.
    pub reconnects: u32,
}

/// First wait before reopening a link; it doubles up to [`MAX_BACKOFF`].
const FIRST_BACKOFF: Duration = Duration::from_millis(100);
/// Longest wait between attempts to reopen a link.
const MAX_BACKOFF: Duration = Duration::from_secs(2);

impl Link {
    /// Opens `port` (`baud` for a serial device), trying `retries` more times with backoff.
    ///
    /// # Errors
    /// The last attempt's error.
    pub fn open(port: &Port, baud: u32, retries: u32) -> io::Result<Self> {
        let stream = connect_with_backoff(port, baud, retries)?;
        Ok(Self { port: port.clone(), retries, stream, sent: 0, received: 0, reconnects: 0 })
    }

    /// Closes the link and opens it again, with backoff.
    ///
    /// # Errors
    /// The last attempt's error.
    pub fn reopen(&mut self, baud: u32) -> io::Result<()> {
        self.stream = connect_with_backoff(&self.port, baud, self.retries)?;
        self.reconnects += 1;
        Ok(())
    }

    /// Sends `line` and its `\n`.
    ///
    /// # Errors
    /// The link's write error.
    pub fn send(&mut self, line: &[u8]) -> io::Result<()> {
        let writer = self.stream.get_mut();
        writer.write_all(line)?;
        writer.write_all(b"\n")?;
        writer.flush()?;
        self.sent += line.len() as u64 + 1;
        Ok(())
    }

    /// Reads one line (without its `\n`) into `line`, waiting until `deadline`.
    ///
    /// # Errors
    /// [`ErrorKind::TimedOut`] at the deadline, [`ErrorKind::UnexpectedEof`] if the link closed,
    /// or the link's read error.
    pub fn receive(&mut self, line: &mut Vec<u8>, deadline: Instant) -> io::Result<()> {
        line.clear();
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Err(io::Error::new(ErrorKind::TimedOut, "no reply before the timeout"));
            }
            self.stream.get_mut().set_timeout(left)?;
            let available = match self.stream.fill_buf() {
                Ok([]) => return Err(io::Error::new(ErrorKind::UnexpectedEof, "the link was closed")),
                Ok(bytes) => bytes,
                Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut | ErrorKind::Interrupted) => {
                    continue;
                }
                Err(e) => return Err(e),
            };
            let (taken, done) = match available.iter().position(|&b| b == b'\n') {
                Some(end) => (end + 1, true),
                None => (available.len(), false),
            };
            line.extend_from_slice(&available[..taken]);
            self.stream.consume(taken);
            self.received += taken as u64;
            if done {
                line.pop();
                return Ok(());
            }
        }
    }
}

/// Opens `port`, retrying `retries` times, waiting 100 ms, 200 ms, … up to 2 s in between.
fn connect_with_backoff(port: &Port, baud: u32, retries: u32) -> io::Result<BufReader<Box<dyn Transport>>> {
    let mut backoff = FIRST_BACKOFF;
    let mut attempt = 0;
    loop {
        match connect(port, baud) {
            Ok(stream) => return Ok(BufReader::new(stream)),
            Err(e) if attempt >= retries => return Err(io::Error::new(e.kind(), format!("{port}: {e}"))),
            Err(_) => {
                std::thread::sleep(backoff);
                backoff = (backoff * 2).min(MAX_BACKOFF);
                attempt += 1;
            }
        }
    }
}

fn connect(port: &Port, baud: u32) -> io::Result<Box<dyn Transport>> {
    match port {
        Port::Tcp(addr) => {
            let stream = TcpStream::connect(addr)?;
            stream.set_nodelay(true)?;
            Ok(Box::new(stream))
        }
        Port::Serial(path) => serial::open(path, baud),
    }
}

mod serial {
    //! Serial devices, through the `serialport` crate (termios on Unix).

    use std::io;
    use std::time::Duration;

    use serialport::SerialPort;

    use super::Transport;

    impl Transport for Box<dyn SerialPort> {
        fn set_timeout(&mut self, timeout: Duration) -> io::Result<()> {
            SerialPort::set_timeout(self.as_mut(), timeout.max(Duration::from_millis(1))).map_err(io::Error::from)
        }
    }

    /// Opens the serial device `path` at `baud`, 8N1, no flow control.
    pub fn open(path: &str, baud: u32) -> io::Result<Box<dyn Transport>> {
        let port = serialport::new(path, baud).timeout(Duration::from_secs(1)).open().map_err(io::Error::from)?;
        Ok(Box::new(port))
    }
}
