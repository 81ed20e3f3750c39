//! The report served on a local port while `pipeline watch` runs: the
//! page (`results/report/index.html`) with a few lines of script that
//! reload it when a run finishes, told by server-sent events
//! (`/events`, the HTML standard's `EventSource`), and the figures beside
//! it (`/figures/<file>`, which the page shows without scripts).
//!
//! A minimal HTTP/1.1 server on the standard library, bound to the
//! loopback address only: `GET` of those three paths, each answer whole
//! (`Content-Length`, `Connection: close`) but the event stream. A request
//! head is read up to 8 KiB and within five seconds, connections are
//! capped, and a figure's name must be a plain file name: no input sizes
//! an allocation or reaches outside the report's directory.

use crate::error::{Error, Result};
use std::io::{Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::time::Duration;

/// The runs the page has seen: a counter each finished run raises, which
/// the event streams wait on.
#[derive(Debug, Default)]
pub struct Runs {
    finished: Mutex<u64>,
    changed: Condvar,
}

impl Runs {
    /// A run finished: every open page reloads.
    pub fn finished(&self) {
        let mut n = self.finished.lock().unwrap_or_else(|e| e.into_inner());
        *n += 1;
        self.changed.notify_all();
    }

    fn current(&self) -> u64 {
        *self.finished.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// The count once it is past `seen`, or after `timeout` as it is.
    fn past(&self, seen: u64, timeout: Duration) -> u64 {
        let n = self.finished.lock().unwrap_or_else(|e| e.into_inner());
        let (n, _) = self
            .changed
            .wait_timeout_while(n, timeout, |n| *n <= seen)
            .unwrap_or_else(|e| e.into_inner());
        *n
    }
}

/// The script the served page gains: reload when the count of finished
/// runs differs from `shown`, the count when the page was served (read
/// before the page's file, so a run finishing in between only costs a
/// reload more); an `EventSource` reconnects by itself after a dropped
/// connection, and its first message already tells a run missed.
fn reload_script(shown: u64) -> String {
    format!(
        "<script>(function(){{var shown='{shown}';\
         new EventSource('/events').onmessage=function(e){{\
         if(e.data!==shown){{location.reload();}}}};}})();</script>"
    )
}

/// At most this many connections at once; more are answered 503.
const CONNECTIONS: usize = 64;
/// A request head longer than this is refused.
const HEAD: usize = 8 << 10;
/// How often an idle event stream says it is alive (a closed page is
/// found out then).
const KEEP_ALIVE: Duration = Duration::from_secs(15);

/// Serves `report` (the report stage's results directory) on
/// `127.0.0.1:port` (0: a free port) in a thread of its own; the address
/// it listens on.
pub fn start(port: u16, report: PathBuf, runs: Arc<Runs>) -> Result<SocketAddr> {
    let address = SocketAddr::from(([127, 0, 0, 1], port));
    let listener = TcpListener::bind(address).map_err(|e| Error::Input {
        path: PathBuf::from(format!("127.0.0.1:{port}")),
        message: format!("cannot listen there ({e}); choose another --port"),
    })?;
    let bound = listener
        .local_addr()
        .map_err(|e| Error::io("the report's server", "find the address of", e))?;
    let open = Arc::new(AtomicUsize::new(0));
    std::thread::spawn(move || {
        for stream in listener.incoming().flatten() {
            let (report, runs, open) = (report.clone(), Arc::clone(&runs), Arc::clone(&open));
            if open.fetch_add(1, Ordering::SeqCst) >= CONNECTIONS {
                open.fetch_sub(1, Ordering::SeqCst);
                let _ = answer(&stream, "503 Service Unavailable", "text/plain", b"busy");
                continue;
            }
            std::thread::spawn(move || {
                let _ = handle(stream, &report, &runs);
                open.fetch_sub(1, Ordering::SeqCst);
            });
        }
    });
    Ok(bound)
}

/// One request, answered.
fn handle(mut stream: TcpStream, report: &Path, runs: &Runs) -> std::io::Result<()> {
    stream.set_read_timeout(Some(Duration::from_secs(5)))?;
    let Some(target) = request_target(&mut stream)? else {
        return answer(&stream, "400 Bad Request", "text/plain", b"expected GET");
    };
    let path = target.split(['?', '#']).next().unwrap_or("");
    match path {
        "/" | "/index.html" => {
            let page = page(report, runs.current());
            answer(
                &stream,
                "200 OK",
                "text/html; charset=utf-8",
                page.as_bytes(),
            )
        }
        "/events" => events(stream, runs),
        _ => match path.strip_prefix("/figures/").filter(|f| plain_name(f)) {
            Some(file) => match std::fs::read(report.join("figures").join(file)) {
                Ok(bytes) => answer(&stream, "200 OK", content_type(file), &bytes),
                Err(_) => answer(&stream, "404 Not Found", "text/plain", b"no such figure"),
            },
            None => answer(&stream, "404 Not Found", "text/plain", b"not found"),
        },
    }
}

/// The target of a `GET` request line, the head read up to [`HEAD`]
/// bytes; none for another method or a malformed head.
fn request_target(stream: &mut TcpStream) -> std::io::Result<Option<String>> {
    let mut head = Vec::new();
    let mut buf = [0u8; 1024];
    while !head.windows(4).any(|w| w == b"\r\n\r\n") {
        let n = stream.read(&mut buf)?;
        if n == 0 || head.len() + n > HEAD {
            return Ok(None);
        }
        head.extend_from_slice(&buf[..n]);
    }
    let text = String::from_utf8_lossy(&head);
    let mut words = text.lines().next().unwrap_or("").split(' ');
    Ok(match (words.next(), words.next()) {
        (Some("GET"), Some(target)) if target.starts_with('/') => Some(target.to_owned()),
        _ => None,
    })
}

/// A figure's file name: letters, digits, `_`, `-`, `.`, not leading.
fn plain_name(name: &str) -> bool {
    !name.is_empty()
        && !name.starts_with('.')
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.'))
}

fn content_type(file: &str) -> &'static str {
    match file.rsplit('.').next().unwrap_or("") {
        "svg" => "image/svg+xml",
        "png" => "image/png",
        "pdf" => "application/pdf",
        _ => "application/octet-stream",
    }
}

/// The report's page with the reload script, or, before the first run
/// made one, a page that waits for it.
fn page(report: &Path, shown: u64) -> String {
    let script = reload_script(shown);
    let html = std::fs::read_to_string(report.join("index.html")).unwrap_or_else(|_| {
        "<!doctype html><html><head><meta charset=\"utf-8\"><title>beam-hinf</title></head>\
         <body><p>No report yet: the first run is on its way.</p></body></html>"
            .to_owned()
    });
    match html.rfind("</body>") {
        Some(at) => format!("{}{script}{}", &html[..at], &html[at..]),
        None => format!("{html}{script}"),
    }
}

/// The event stream: the count of finished runs now, and again each time
/// it changes.
fn events(mut stream: TcpStream, runs: &Runs) -> std::io::Result<()> {
    stream.write_all(
        b"HTTP/1.1 200 OK\r\nContent-Type: text/event-stream\r\nCache-Control: no-store\r\n\
          Connection: keep-alive\r\n\r\nretry: 1000\n",
    )?;
    let mut seen = runs.current();
    write!(stream, "data: {seen}\n\n")?;
    stream.flush()?;
    loop {
        let now = runs.past(seen, KEEP_ALIVE);
        if now == seen {
            stream.write_all(b": alive\n\n")?;
        } else {
            seen = now;
            write!(stream, "data: {seen}\n\n")?;
        }
        stream.flush()?;
    }
}

fn answer(mut stream: &TcpStream, status: &str, kind: &str, body: &[u8]) -> std::io::Result<()> {
    write!(
        stream,
        "HTTP/1.1 {status}\r\nContent-Type: {kind}\r\nContent-Length: {}\r\n\
         Cache-Control: no-store\r\nConnection: close\r\n\r\n",
        body.len()
    )?;
    stream.write_all(body)?;
    stream.flush()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn get(address: SocketAddr, request: &str) -> String {
        let mut s = TcpStream::connect(address).unwrap();
        s.write_all(request.as_bytes()).unwrap();
        let mut out = String::new();
        s.read_to_string(&mut out).unwrap();
        out
    }

    /// The page gains its reload script, figures are served by plain name
    /// only, and anything else is refused.
    #[test]
    fn the_page_figures_and_nothing_else_are_served() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::create_dir_all(dir.path().join("figures")).unwrap();
        std::fs::write(
            dir.path().join("index.html"),
            "<html><body>γ0</body></html>",
        )
        .unwrap();
        std::fs::write(dir.path().join("figures/a.svg"), "<svg/>").unwrap();
        std::fs::write(dir.path().join("secret.txt"), "no").unwrap();
        let address = start(0, dir.path().to_owned(), Arc::default()).unwrap();
        let page = get(address, "GET / HTTP/1.1\r\nHost: x\r\n\r\n");
        assert!(page.starts_with("HTTP/1.1 200 OK"), "{page}");
        assert!(
            page.contains("γ0") && page.contains("EventSource('/events')"),
            "{page}"
        );
        assert!(page.find("EventSource").unwrap() < page.find("</body>").unwrap());
        let figure = get(address, "GET /figures/a.svg HTTP/1.1\r\n\r\n");
        assert!(
            figure.contains("image/svg+xml") && figure.ends_with("<svg/>"),
            "{figure}"
        );
        for refused in [
            "GET /figures/../secret.txt HTTP/1.1\r\n\r\n",
            "GET /secret.txt HTTP/1.1\r\n\r\n",
            "GET /figures/.hidden HTTP/1.1\r\n\r\n",
        ] {
            assert!(
                get(address, refused).starts_with("HTTP/1.1 404"),
                "{refused}"
            );
        }
        assert!(get(address, "POST / HTTP/1.1\r\n\r\n").starts_with("HTTP/1.1 400"));
        let long = format!("GET /{} HTTP/1.1\r\n\r\n", "a".repeat(HEAD * 2));
        let mut s = TcpStream::connect(address).unwrap();
        let _ = s.write_all(long.as_bytes());
        let mut out = String::new();
        let _ = s.read_to_string(&mut out);
        assert!(out.is_empty() || out.starts_with("HTTP/1.1 400"), "{out}");
    }

    /// An event stream says the count at once and each new one as a run
    /// finishes.
    #[test]
    fn an_event_stream_tells_each_finished_run() {
        let dir = tempfile::tempdir().unwrap();
        let runs = Arc::new(Runs::default());
        let address = start(0, dir.path().to_owned(), Arc::clone(&runs)).unwrap();
        let mut s = TcpStream::connect(address).unwrap();
        s.write_all(b"GET /events HTTP/1.1\r\n\r\n").unwrap();
        let mut seen = String::new();
        let mut buf = [0u8; 256];
        let mut read_until = |s: &mut TcpStream, want: &str, seen: &mut String| {
            while !seen.contains(want) {
                let n = s.read(&mut buf).unwrap();
                assert!(n > 0, "closed before {want:?}: {seen}");
                seen.push_str(&String::from_utf8_lossy(&buf[..n]));
            }
        };
        read_until(&mut s, "data: 0\n\n", &mut seen);
        assert!(seen.contains("text/event-stream"), "{seen}");
        runs.finished();
        read_until(&mut s, "data: 1\n\n", &mut seen);
    }
}
