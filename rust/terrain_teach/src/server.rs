//! The teaching page's HTTP server (tiny_http, one thread): the page itself and a small JSON/PNG
//! API over [`TeachState`]. Bound to loopback by default; any other address needs a token, and
//! then every request must carry it (`X-Terrain-Token` header or `token` query parameter).

use crate::state::{TeachError, TeachState};
use std::io::Read;
use std::net::{IpAddr, SocketAddr};
use std::sync::{Arc, Mutex};
use tiny_http::{Header, Method, Request, Response, Server, StatusCode};

/// The page: one static file, no build step.
pub const PAGE: &str = include_str!("../static/index.html");
/// Largest request body accepted (a stroke mask of 1920x1080 is 2 MB) [bytes].
pub const MAX_BODY: usize = 8 << 20;

/// Where the robot's classifier is: the node publishes pushed models over ROS.
pub trait Robot: Send + Sync {
    /// Sends a model file's bytes to the robot's classifier.
    fn push(&self, model_json: &str) -> Result<(), String>;
}

#[derive(Debug, Clone, PartialEq)]
pub struct ServerConfig {
    pub bind: String,
    pub token: String,
}

impl ServerConfig {
    /// The address, refusing a non-loopback one without a token.
    pub fn address(&self) -> Result<SocketAddr, String> {
        let addr: SocketAddr =
            self.bind.parse().map_err(|e| format!("bind address {:?}: {e} (expected IP:PORT)", self.bind))?;
        let loopback = match addr.ip() {
            IpAddr::V4(ip) => ip.is_loopback(),
            IpAddr::V6(ip) => ip.is_loopback(),
        };
        if !loopback && self.token.is_empty() {
            return Err(format!("refusing to serve on {addr} without a token: set ~token, or bind to 127.0.0.1"));
        }
        Ok(addr)
    }
}

/// Starts the server on its own thread; returns the address it listens on (port 0 picks one).
pub fn serve(cfg: &ServerConfig, state: Arc<Mutex<TeachState>>, robot: Arc<dyn Robot>) -> Result<SocketAddr, String> {
    let addr = cfg.address()?;
    let server = Server::http(addr).map_err(|e| format!("cannot listen on {addr}: {e}"))?;
    let bound = server.server_addr().to_ip().ok_or("not an IP listener")?;
    let token = cfg.token.clone();
    std::thread::Builder::new()
        .name("teach-http".into())
        .spawn(move || {
            for req in server.incoming_requests() {
                handle(req, &token, &state, robot.as_ref());
            }
        })
        .map_err(|e| e.to_string())?;
    Ok(bound)
}

/// A query value, decoded as browsers encode them (`+`, `%xx`): names of saved label sets,
/// class names, the token.
fn query(url: &str, key: &str) -> Option<String> {
    let (_, q) = url.split_once('?')?;
    form_urlencoded::parse(q.as_bytes()).find(|(k, _)| k == key).map(|(_, v)| v.into_owned())
}

type Reply = Response<std::io::Cursor<Vec<u8>>>;

fn json(code: u16, v: serde_json::Value) -> Reply {
    Response::from_data(v.to_string().into_bytes())
        .with_status_code(StatusCode(code))
        .with_header(Header::from_bytes("Content-Type", "application/json").unwrap())
}

fn error(code: u16, what: impl ToString) -> Reply {
    json(code, serde_json::json!({ "error": what.to_string() }))
}

fn teach_error(e: TeachError) -> Reply {
    let code = match e {
        TeachError::NoFrame(_) => 404,
        TeachError::Io(_) => 500,
        _ => 400,
    };
    error(code, e)
}

fn png(w: usize, h: usize, data: Vec<u8>, rgb: bool) -> Reply {
    let mut out = std::io::Cursor::new(Vec::new());
    let r = if rgb {
        image::RgbImage::from_raw(w as u32, h as u32, data).expect("size").write_to(&mut out, image::ImageFormat::Png)
    } else {
        image::GrayImage::from_raw(w as u32, h as u32, data).expect("size").write_to(&mut out, image::ImageFormat::Png)
    };
    match r {
        Ok(()) => Response::from_data(out.into_inner())
            .with_header(Header::from_bytes("Content-Type", "image/png").unwrap())
            .with_header(Header::from_bytes("Cache-Control", "no-store").unwrap()),
        Err(e) => error(500, e),
    }
}

/// `/api/<what>/<id>[.png]` → id.
fn id_in(path: &str, prefix: &str) -> Option<u32> {
    path.strip_prefix(prefix)?.trim_end_matches(".png").parse().ok()
}

fn handle(mut req: Request, token: &str, state: &Mutex<TeachState>, robot: &dyn Robot) {
    let url = req.url().to_string();
    let path = url.split('?').next().unwrap_or("").to_string();
    if !token.is_empty() {
        let header =
            req.headers().iter().find(|h| h.field.equiv("X-Terrain-Token")).map(|h| h.value.as_str().to_string());
        if header.as_deref() != Some(token) && query(&url, "token").as_deref() != Some(token) {
            let _ = req.respond(error(401, "this teaching page needs its token"));
            return;
        }
    }
    let mut body = Vec::new();
    if matches!(req.method(), Method::Post | Method::Put) {
        if req.body_length().is_some_and(|n| n > MAX_BODY) {
            let _ = req.respond(error(413, format!("request body over {MAX_BODY} bytes")));
            return;
        }
        if let Err(e) = req.as_reader().take(MAX_BODY as u64 + 1).read_to_end(&mut body) {
            let _ = req.respond(error(400, e));
            return;
        }
        if body.len() > MAX_BODY {
            let _ = req.respond(error(413, format!("request body over {MAX_BODY} bytes")));
            return;
        }
    }
    let reply = route(req.method(), &path, &url, body, state, robot);
    let _ = req.respond(reply);
}

/// How many regions the page suggests painting next.
const SUGGESTIONS: usize = 5;

fn route(method: &Method, path: &str, url: &str, body: Vec<u8>, state: &Mutex<TeachState>, robot: &dyn Robot) -> Reply {
    let mut s = state.lock().unwrap();
    match (method, path) {
        (Method::Get, "/") | (Method::Get, "/index.html") => Response::from_data(PAGE.as_bytes().to_vec())
            .with_header(Header::from_bytes("Content-Type", "text/html; charset=utf-8").unwrap()),
        (Method::Get, "/api/state") => json(200, s.summary()),
        (Method::Get, "/api/suggest") => s.suggestions(SUGGESTIONS).map_or_else(teach_error, |v| json(200, v)),
        (Method::Get, "/api/self_check") => s.self_check().map_or_else(teach_error, |v| json(200, v)),
        (Method::Get, p) if p.starts_with("/api/frame/") => {
            match id_in(p, "/api/frame/").ok_or(TeachError::NoFrame(0)).and_then(|id| s.frame(id)) {
                Ok(f) => png(f.width, f.height, f.rgb.clone(), true),
                Err(e) => teach_error(e),
            }
        }
        (Method::Get, p) if p.starts_with("/api/overlay/") => {
            match id_in(p, "/api/overlay/").ok_or(TeachError::NoFrame(0)).and_then(|id| s.overlay(id)) {
                Ok((w, h, rgb)) => png(w, h, rgb, true),
                Err(e) => teach_error(e),
            }
        }
        (Method::Get, p) if p.starts_with("/api/labels/") => match id_in(p, "/api/labels/")
            .ok_or(TeachError::NoFrame(0))
            .and_then(|id| s.labels(id).map(|l| (l.width, l.height, l.label.clone())))
        {
            Ok((w, h, l)) => png(w, h, l, false),
            Err(e) => teach_error(e),
        },
        (Method::Get, p) if p.starts_with("/api/strokes/") => match id_in(p, "/api/strokes/")
            .ok_or(TeachError::NoFrame(0))
            .and_then(|id| s.frame(id))
        {
            Ok(f) => png(f.width, f.height, f.strokes.clone().unwrap_or_else(|| vec![0; f.width * f.height]), false),
            Err(e) => teach_error(e),
        },
        (Method::Get, p) if p.starts_with("/api/probe/") => {
            let (x, y) = (query(url, "x").and_then(|v| v.parse().ok()), query(url, "y").and_then(|v| v.parse().ok()));
            match (id_in(p, "/api/probe/"), x, y) {
                (Some(id), Some(x), Some(y)) => s.probe(id, x, y).map_or_else(teach_error, |v| json(200, v)),
                _ => error(400, "probe needs /api/probe/ID?x=X&y=Y"),
            }
        }
        (Method::Post | Method::Put, p) if p.starts_with("/api/strokes/") => match id_in(p, "/api/strokes/") {
            Some(id) => s
                .set_strokes(id, body)
                .map_or_else(teach_error, |n| json(200, serde_json::json!({ "frame": id, "painted": n }))),
            None => error(400, "strokes go to /api/strokes/ID"),
        },
        (Method::Post, "/api/train") => match s.train() {
            Ok(r) => json(
                200,
                serde_json::json!({ "version": r.version, "ms": r.ms, "pixels": r.pixels, "frames": r.frames }),
            ),
            Err(e) => teach_error(e),
        },
        (Method::Post, "/api/push") => match s.model_bytes() {
            Ok((version, bytes)) => match robot.push(&String::from_utf8_lossy(&bytes)) {
                Ok(()) => json(200, serde_json::json!({ "pushed": version })),
                Err(e) => error(502, format!("push failed: {e}")),
            },
            Err(e) => teach_error(e),
        },
        (Method::Post, "/api/pause") => {
            s.paused = query(url, "on").as_deref() != Some("false");
            json(200, serde_json::json!({ "paused": s.paused }))
        }
        (Method::Post, "/api/class") => {
            let (id, name, cost) = (
                query(url, "id").and_then(|v| v.parse().ok()),
                query(url, "name"),
                query(url, "cost").and_then(|v| v.parse().ok()),
            );
            match (id, name, cost) {
                (Some(id), Some(name), Some(cost)) => {
                    s.set_class(id, &name, cost).map_or_else(teach_error, |_| json(200, s.summary()["classes"].clone()))
                }
                _ => error(400, "class needs id, name and cost (0..100)"),
            }
        }
        (Method::Post, "/api/save") => match query(url, "name") {
            Some(n) => s.save(&n).map_or_else(teach_error, |d| json(200, serde_json::json!({ "saved": n, "dir": d }))),
            None => error(400, "save needs a name"),
        },
        (Method::Post, "/api/load") => match query(url, "name") {
            Some(n) => {
                s.load(&n).map_or_else(teach_error, |k| json(200, serde_json::json!({ "loaded": n, "frames": k })))
            }
            None => error(400, "load needs a name"),
        },
        _ => error(404, format!("no {method} {path}")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    struct NoRobot;
    impl Robot for NoRobot {
        fn push(&self, _: &str) -> Result<(), String> {
            Err("no robot here".into())
        }
    }

    #[test]
    fn loopback_by_default_tokens_elsewhere() {
        assert!(ServerConfig { bind: "127.0.0.1:0".into(), token: String::new() }.address().is_ok());
        let open = ServerConfig { bind: "0.0.0.0:8765".into(), token: String::new() }.address().unwrap_err();
        assert!(open.starts_with("refusing to serve on 0.0.0.0:8765 without a token"), "{open}");
        assert!(ServerConfig { bind: "0.0.0.0:8765".into(), token: "t".into() }.address().is_ok());
        assert!(ServerConfig { bind: "localhost".into(), token: String::new() }.address().is_err());
        assert_eq!(query("/api/save?x=1&name=a%20b+c%2", "name").as_deref(), Some("a b c%2"));
        assert_eq!(query("/api/save?name=%C3%A9t%C3%A9", "name").as_deref(), Some("été"));
        assert_eq!(query("/api/save", "name"), None);
    }

    #[test]
    fn api_answers_and_refuses() {
        let bb =
            terrain_features::backbone::by_name("efficientnet-lite0", &terrain_features::backbone::default_weights())
                .unwrap();
        let state = Arc::new(Mutex::new(TeachState::new(bb, std::env::temp_dir().join("terrain_teach_api"))));
        state.lock().unwrap().add_frame(vec![100; 64 * 64 * 3], 64, 64, "test".into(), false);
        let addr =
            serve(&ServerConfig { bind: "127.0.0.1:0".into(), token: "tok".into() }, state, Arc::new(NoRobot)).unwrap();
        let url = |p: &str| format!("http://{addr}{p}");
        assert!(matches!(ureq::get(&url("/api/state")).call(), Err(ureq::Error::Status(401, _))));
        let page = ureq::get(&url("/?token=tok")).call().unwrap().into_string().unwrap();
        assert!(page.contains("<canvas id=\"canvas\">"));
        let s = ureq::get(&url("/api/state?token=tok")).call().unwrap().into_string().unwrap();
        assert!(s.contains("\"width\":64"), "{s}");
        let err = |r: Result<ureq::Response, ureq::Error>| match r {
            Err(ureq::Error::Status(code, resp)) => (code, resp.into_string().unwrap()),
            other => panic!("expected an error, got {other:?}"),
        };
        let (code, body) = err(ureq::post(&url("/api/strokes/1?token=tok")).send_bytes(&[1, 2]));
        assert_eq!(code, 400);
        assert!(body.contains("strokes are 2 bytes; frame 1 needs 4096"), "{body}");
        assert_eq!(err(ureq::post(&url("/api/train?token=tok")).send_bytes(&[])).0, 400);
        assert_eq!(
            err(ureq::post(&url("/api/push?token=tok")).send_bytes(&[])).1,
            "{\"error\":\"no model yet: train first\"}"
        );
        assert_eq!(err(ureq::get(&url("/api/frame/9.png?token=tok")).call()).0, 404);
        let big = vec![0u8; MAX_BODY + 10];
        assert_eq!(err(ureq::post(&url("/api/strokes/1?token=tok")).send_bytes(&big)).0, 413);
    }
}
