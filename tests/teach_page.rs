//! The teaching page end to end, in a real headless browser (Debian's chromium, driven over the
//! W3C WebDriver protocol by chromedriver): the teach node serves frames from the simulated bag;
//! the test paints strokes with the pointer on one frame, presses Train, checks the labels of
//! another frame against the simulator's truth, presses Push, and checks that the running
//! classifier node reports the new model version. Screenshot: `target/tmp/teach_page.png`.

use serde_json::{json, Value};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};
use terrain_replay::truth_eval::SurfaceIou;
use terrain_replay::{sample, RosGraph};
use terrain_sim::scene::Class;
use terrain_sim::teacher_strokes::teach_label;
use terrain_tests::Sample;

const ELEMENT: &str = "element-6066-11e4-a52e-4f735466cecf";

fn free_port() -> u16 {
    terrain_replay::ros_graph::free_port().unwrap()
}

fn wait_for<T>(what: &str, timeout: Duration, mut f: impl FnMut() -> Option<T>) -> T {
    let start = Instant::now();
    loop {
        if let Some(v) = f() {
            return v;
        }
        assert!(start.elapsed() < timeout, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(250));
    }
}

/// The page's state, or `None` while it does not answer (a request gives up after 10 s, so a
/// port some other server holds cannot stall the test).
fn page_state(page: &str) -> Option<Value> {
    ureq::get(&format!("{page}/api/state")).timeout(Duration::from_secs(10)).call().ok()?.into_json().ok()
}

/// Starts terrain_teach on a free loopback port with `args` and returns its page's URL once it
/// answers.
fn start_teach(g: &mut RosGraph, args: &[&str]) -> String {
    start_teach_on(g, "127.0.0.1", args, |page| page_state(page).is_some())
}

/// The HTTP status the page gives `/api/state` without a token, or `None` while it does not
/// answer (as [`page_state`], a request gives up after 10 s).
fn state_status(page: &str) -> Option<u16> {
    match ureq::get(&format!("{page}/api/state")).timeout(Duration::from_secs(10)).call() {
        Ok(r) => Some(r.status()),
        Err(ureq::Error::Status(code, _)) => Some(code),
        Err(_) => None,
    }
}

/// Starts terrain_teach bound to `host` on a free port with `args` and returns its page's
/// loopback URL once `answers` says it does. Another process can take the port between
/// `free_port` and the node's bind (a ROS node's XML-RPC server binds port 0 too); the node
/// then exits with "Address already in use" and is started again on another port.
fn start_teach_on(g: &mut RosGraph, host: &str, args: &[&str], answers: impl Fn(&str) -> bool) -> String {
    for attempt in 0..3 {
        let (name, port) = (format!("teach_{host}_{attempt}"), free_port());
        let bind = format!("_bind:={host}:{port}");
        let mut all = vec!["terrain_nav", "terrain_teach", bind.as_str()];
        all.extend_from_slice(args);
        g.spawn(&name, "rosrun", &all).unwrap();
        let page = format!("http://127.0.0.1:{port}");
        let start = Instant::now();
        while start.elapsed() < Duration::from_secs(90) {
            if answers(&page) {
                return page;
            }
            if g.exit_status(&name).is_some() {
                let log = g.log_of(&name);
                assert!(log.contains("Address already in use"), "terrain_teach exited: {log}");
                eprintln!("[teach] port {port} was taken before terrain_teach bound it; another");
                break;
            }
            std::thread::sleep(Duration::from_millis(250));
        }
        assert!(start.elapsed() < Duration::from_secs(90), "timed out waiting for the teaching page");
    }
    panic!("three free ports in turn were taken before terrain_teach bound them");
}

/// A W3C WebDriver session, just the calls this test needs.
struct Browser {
    base: String,
    driver: Child,
}

impl Browser {
    fn start() -> Browser {
        let port = free_port();
        let driver = Command::new("chromedriver")
            .arg(format!("--port={port}"))
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("chromedriver (scripts/setup.sh installs chromium-driver)");
        let root = format!("http://127.0.0.1:{port}");
        wait_for("chromedriver", Duration::from_secs(30), || ureq::get(&format!("{root}/status")).call().ok());
        let caps = json!({ "capabilities": { "alwaysMatch": { "browserName": "chrome", "goog:chromeOptions": {
            "binary": "/usr/bin/chromium",
            "args": ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-dev-shm-usage", "--window-size=1700,1300"] } } } });
        let r: Value =
            ureq::post(&format!("{root}/session")).send_json(caps).expect("a chromium session").into_json().unwrap();
        let id = r["value"]["sessionId"].as_str().expect("session id").to_string();
        Browser { base: format!("{root}/session/{id}"), driver }
    }
    fn post(&self, path: &str, body: Value) -> Value {
        let r = ureq::post(&format!("{}{path}", self.base))
            .send_json(body)
            .unwrap_or_else(|e| panic!("webdriver {path}: {e}"));
        r.into_json::<Value>().unwrap()["value"].clone()
    }
    fn get(&self, path: &str) -> Value {
        ureq::get(&format!("{}{path}", self.base))
            .call()
            .unwrap_or_else(|e| panic!("webdriver {path}: {e}"))
            .into_json::<Value>()
            .unwrap()["value"]
            .clone()
    }
    fn script(&self, js: &str) -> Value {
        self.post("/execute/sync", json!({ "script": js, "args": [] }))
    }
    fn find(&self, css: &str) -> String {
        let v = self.post("/element", json!({ "using": "css selector", "value": css }));
        v[ELEMENT].as_str().unwrap_or_else(|| panic!("no element {css}: {v}")).to_string()
    }
    fn click(&self, css: &str) {
        let e = self.find(css);
        self.post(&format!("/element/{e}/click"), json!({}));
    }
    fn text(&self, css: &str) -> String {
        let e = self.find(css);
        self.get(&format!("/element/{e}/text")).as_str().unwrap_or("").to_string()
    }
    /// The pointer resting over element `e` at `p` (pixels from its top-left corner).
    fn hover(&self, e: &str, size: (i64, i64), p: (i64, i64)) {
        let at = json!({ "type": "pointerMove", "duration": 50, "origin": { ELEMENT: e }, "x": p.0 - size.0 / 2, "y": p.1 - size.1 / 2 });
        self.post("/actions", json!({ "actions": [{ "type": "pointer", "id": "mouse", "parameters": { "pointerType": "mouse" }, "actions": [at] }] }));
    }

    /// A pointer drag over element `e` from `a` to `b`, in pixels from its top-left corner
    /// (WebDriver's element origin is the element's centre).
    fn drag(&self, e: &str, size: (i64, i64), a: (i64, i64), b: (i64, i64)) {
        let at = |p: (i64, i64)| json!({ "type": "pointerMove", "duration": 0, "origin": { ELEMENT: e }, "x": p.0 - size.0 / 2, "y": p.1 - size.1 / 2 });
        let mut to = at(b);
        to["duration"] = json!(150);
        let actions = json!({ "actions": [{ "type": "pointer", "id": "mouse", "parameters": { "pointerType": "mouse" }, "actions": [
            at(a), { "type": "pointerDown", "button": 0 }, to, { "type": "pointerUp", "button": 0 } ] }] });
        self.post("/actions", actions);
    }
}

impl Drop for Browser {
    fn drop(&mut self) {
        let _ = ureq::delete(&self.base).call();
        let _ = self.driver.kill();
        let _ = self.driver.wait();
    }
}

/// Horizontal 40 px segments, 4 px clear of anything else above and below, inside pixels of
/// one teaching label, spread over the image as a person spreads strokes (near and far, left and
/// right): rows visited in a scattered order, one segment per row. Deterministic.
fn segments(class: &[u8], w: usize, h: usize, label: u8, n: usize) -> Vec<((i64, i64), (i64, i64))> {
    let is = |x: usize, y: usize| teach_label(class[y * w + x]) == Some(label);
    let rows: Vec<usize> = (40..h - 10).step_by(7).collect();
    let mut out = Vec::new();
    for k in 0..rows.len() {
        let y = rows[(k * 37) % rows.len()];
        let starts = (0..(w - 60) / 9).map(|j| 10 + (j * 9 * 7 + y * 13) % (w - 60));
        if let Some(x) = starts.into_iter().find(|&x| (x..x + 44).all(|u| (y - 4..=y + 4).all(|v| is(u, v)))) {
            out.push(((x as i64 + 2, y as i64), (x as i64 + 42, y as i64)));
        }
        if out.len() >= n {
            break;
        }
    }
    out
}

#[test]
fn teach_in_the_browser_and_push_to_the_robot() {
    let Sample { bag, truth, work } = Sample::open("teach_page");
    let mut g = RosGraph::start(&work).unwrap();
    g.spawn("classifier", "rosrun", &["terrain_nav", "terrain_classifier"]).unwrap();
    let (bag_arg, store) =
        (format!("_bag:={}", bag.display()), format!("_store_dir:={}", work.join("store").display()));
    let page = start_teach(
        &mut g,
        &[
            &bag_arg,
            "_bag_every:=20",
            "_max_frames:=11",
            &store,
            "model:=/terrain_classifier/model",
            "model_info:=/terrain_classifier/model_info",
        ],
    );
    let state = page_state(&page).expect("the page answered a moment ago");
    let frames = state["frames"].as_array().unwrap();
    assert_eq!(frames.len(), 11, "every 20th of the bag's 201 frames: {state}");
    g.wait_for_subscriber("/terrain_classifier/model", "/terrain_classifier", Duration::from_secs(60)).unwrap();
    // Frame ids follow the bag: id k is the bag's image 20·(k−1); teach on image 20 (id 2).
    let stamp_of = |f: &Value| -> terrain_bag::Time {
        let s = f["source"].as_str().unwrap().rsplit(' ').next().unwrap();
        let (sec, nsec) = s.split_once('.').unwrap();
        terrain_bag::Time { sec: sec.parse().unwrap(), nsec: nsec.parse().unwrap() }
    };
    let teach = &frames[1];
    let teach_frame = truth.frame_at(stamp_of(teach)).unwrap();
    assert_eq!(teach_frame, sample::TEACH_FRAME);

    let b = Browser::start();
    b.post("/url", json!({ "url": page }));
    wait_for("the frame strip", Duration::from_secs(30), || {
        (b.script("return document.querySelectorAll('#frames img').length").as_u64() == Some(11)).then_some(())
    });
    b.click("#frames img[data-id=\"2\"]");
    b.script("const s = document.getElementById('brush'); s.value = 6; s.dispatchEvent(new Event('input'));");
    let canvas = b.find("#canvas");
    let (w, h) = (truth.width as usize, truth.height as usize);
    wait_for("the frame on the canvas", Duration::from_secs(10), || {
        (b.script("return document.getElementById('canvas').width").as_u64() == Some(w as u64)).then_some(())
    });
    let class = truth.class(teach_frame).unwrap();
    let mut painted = 0;
    for label in [1u8, 2] {
        b.click(&format!("button.class[data-id=\"{label}\"]"));
        for (a, z) in segments(&class, w, h, label, 14) {
            b.drag(&canvas, (w as i64, h as i64), a, z);
            painted += 1;
        }
    }
    assert!(painted >= 20, "only {painted} strokes fit the regions");
    // Every stroke reached the server: the painted count it reports and its stroke PNG agree
    // (read together until they do: the last strokes may still be uploading between the two reads).
    let (strokes_px, strokes) = wait_for("the strokes upload", Duration::from_secs(20), || {
        let n = page_state(&page)?["frames"][1]["painted"].as_u64()?;
        let strokes = get_png(&format!("{page}/api/strokes/2.png"));
        let stroked = strokes.iter().filter(|&&s| s != 0).count() as u64;
        (n > 0 && stroked == n).then_some((n, strokes))
    });
    // The strokes landed where they were drawn: on pixels of their own class.
    let on_class = strokes.iter().zip(&class).filter(|(&s, &c)| s != 0 && teach_label(c) == Some(s)).count();
    let stroked = strokes.iter().filter(|&&s| s != 0).count();
    assert!(
        stroked > 0 && on_class as f64 >= 0.98 * stroked as f64,
        "{on_class} of {stroked} stroked pixels on their class"
    );
    b.click("#train");
    let status = wait_for("training", Duration::from_secs(60), || {
        Some(b.text("#status")).filter(|t| t.starts_with("trained") || t.starts_with("training failed"))
    });
    assert!(status.starts_with("trained in"), "{status}");
    wait_for("the overlays", Duration::from_secs(30), || {
        (b.script("return [...document.querySelectorAll('#overlays img')].filter(i => i.complete && i.naturalWidth > 0).length").as_u64() >= Some(2)).then_some(())
    });
    // Where to paint next: after Train the page lists the regions to paint, and a click on one
    // goes to its frame.
    let suggested = wait_for("the suggestions", Duration::from_secs(30), || {
        let n = b.script("return document.querySelectorAll('#suggest button').length").as_u64()?;
        (n >= 1).then(|| b.script("return document.querySelector('#suggest button').dataset.frame"))
    });
    let suggested = suggested.as_str().expect("a frame id").to_string();
    b.click("#suggest button");
    wait_for("the suggested frame on the canvas", Duration::from_secs(10), || {
        (b.script("return document.querySelector('#frames img.current').dataset.id").as_str()
            == Some(suggested.as_str()))
        .then_some(())
    });
    let listed: Value =
        ureq::get(&format!("{page}/api/suggest")).timeout(Duration::from_secs(30)).call().unwrap().into_json().unwrap();
    assert!(
        listed
            .as_array()
            .is_some_and(|l| !l.is_empty()
                && l.iter().all(|s| ["untaught", "unpainted", "unsure"].iter().any(|w| s["why"] == *w))),
        "{listed}"
    );
    eprintln!("[teach] paint next: {listed}");
    // The self-check before a push: after Train the page says what to expect of the model,
    // each stroke left out in turn.
    let check = wait_for("the self-check", Duration::from_secs(60), || {
        Some(b.text("#selfcheck")).filter(|t| t.starts_with("self-check: expected accuracy"))
    });
    assert!(check.contains("drivable ") && check.contains("obstacle ") && check.contains(" strokes"), "{check}");
    assert!(check.contains("; unpainted ") && check.contains(" % (kinds no stroke touched"), "{check}");
    eprintln!("[teach] {check}");
    b.click("#frames img[data-id=\"2\"]");
    wait_for("frame 2 on the canvas again", Duration::from_secs(10), || {
        (b.script("return document.querySelector('#frames img.current').dataset.id").as_str() == Some("2"))
            .then_some(())
    });
    // Hover: per-class probability and novelty of the pixel under the pointer.
    b.hover(&canvas, (w as i64, h as i64), (320, 400));
    let probe =
        wait_for("the probe panel", Duration::from_secs(20), || Some(b.text("#probe")).filter(|t| t.starts_with("(")));
    assert!(probe.starts_with("(320, 400)") && probe.contains("drivable: ") && probe.contains("obstacle: "), "{probe}");
    eprintln!("[teach] {painted} strokes, {strokes_px} px; {status}; probe panel: {probe:?}");

    // A few strokes on a second frame: strokes accumulate over frames and Train uses them all.
    b.click("#frames img[data-id=\"3\"]");
    wait_for("frame 3 on the canvas", Duration::from_secs(10), || {
        (b.script("return document.querySelector('#frames img.current').dataset.id").as_str() == Some("3"))
            .then_some(())
    });
    let class3 = truth.class(truth.frame_at(stamp_of(&frames[2])).unwrap()).unwrap();
    for label in [1u8, 2] {
        b.click(&format!("button.class[data-id=\"{label}\"]"));
        for (a, z) in segments(&class3, w, h, label, 4) {
            b.drag(&canvas, (w as i64, h as i64), a, z);
        }
    }
    wait_for("frame 3's strokes", Duration::from_secs(20), || {
        (page_state(&page)?["frames"][2]["painted"].as_u64()? > 0).then_some(())
    });
    // Undo takes back the last stroke, on the page and on the server.
    let painted_on_3 = |page: &str| -> Option<u64> { page_state(page)?["frames"][2]["painted"].as_u64() };
    let before = wait_for("frame 3's count", Duration::from_secs(10), || painted_on_3(&page));
    b.drag(&canvas, (w as i64, h as i64), (100, 300), (300, 300));
    wait_for("the extra stroke", Duration::from_secs(10), || painted_on_3(&page).filter(|&n| n > before));
    b.click("#undo");
    wait_for("the undo", Duration::from_secs(10), || painted_on_3(&page).filter(|&n| n == before));
    b.click("#train");
    let status = wait_for("training on two frames", Duration::from_secs(60), || {
        Some(b.text("#status")).filter(|t| t.contains("of 2 frame(s)") || t.starts_with("training failed"))
    });
    assert!(status.starts_with("trained in") && status.contains("of 2 frame(s)"), "{status}");
    let version = status.rsplit(' ').next().unwrap().to_string();
    eprintln!("[teach] {status}");

    // The labels of other frames against the truth: the one with the most mud in view.
    let mut best = None;
    for f in &frames[3..] {
        let k = truth.frame_at(stamp_of(f)).unwrap();
        let mud = truth.class(k).unwrap().iter().filter(|&&c| c == Class::Mud as u8).count();
        if best.is_none_or(|(_, m, _)| mud > m) {
            best = Some((f["id"].as_u64().unwrap(), mud, k));
        }
    }
    let (id, mud, k) = best.unwrap();
    let labels = get_png(&format!("{page}/api/labels/{id}.png"));
    let t = truth.class(k).unwrap();
    let other = SurfaceIou::of(&labels, &t);
    let (drivable, obstacle) = (other.drivable(), other.mud());
    let own = get_png(&format!("{page}/api/labels/2.png"));
    let hist = |l: &[u8]| (0..3u8).map(|c| l.iter().filter(|&&x| x == c).count()).collect::<Vec<_>>();
    let taught = SurfaceIou::of(&own, &class);
    eprintln!(
        "[teach] taught frame: drivable IoU {:.3}, mud IoU {:.3}; label histograms {:?} {:?}",
        taught.drivable(),
        taught.mud(),
        hist(&own),
        hist(&labels)
    );
    eprintln!(
        "[teach] frame {id} (truth frame {k}, {mud} mud pixels): drivable IoU {drivable:.3}, mud IoU {obstacle:.3}"
    );
    // Measured 2026-12-13: 28 strokes (7532 px) on one frame trained in ~240 ms, 8 more on a
    // second in ~110 ms (features cached); on truth frame 60 drivable IoU 0.989, mud IoU 0.954.
    assert!(drivable > 0.95, "drivable IoU {drivable:.3}");
    assert!(mud > 2000 && obstacle > 0.85, "mud IoU {obstacle:.3} over {mud} truth pixels");

    b.click("#push");
    let robot = wait_for("the robot's acknowledgement", Duration::from_secs(60), || {
        Some(b.text("#robot")).filter(|t| t.contains('✓'))
    });
    assert_eq!(robot, format!("robot runs {version} ✓"));
    let info = g
        .wait_for_message("/terrain_classifier/model_info", Duration::from_secs(30), |s| s.contains(&version))
        .unwrap();
    assert!(info.contains(&format!("model {version} backbone efficientnet-lite0")), "{info}");

    // Save the label set and model by name.
    let name = b.find("#name");
    b.post(&format!("/element/{name}/value"), json!({ "text": "sample-path" }));
    b.click("#save");
    wait_for("the save", Duration::from_secs(20), || Some(b.text("#status")).filter(|t| t == "saved sample-path"));
    assert!(
        work.join("store/sample-path/model.json").is_file()
            && work.join("store/sample-path/frame_2_strokes.png").is_file()
    );

    let shot = b.get("/screenshot");
    let png = base64_decode(shot.as_str().unwrap());
    let path = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("teach_page.png");
    std::fs::write(&path, &png).unwrap();
    eprintln!("[teach] screenshot {}", path.display());
    drop(b);
    drop(g);
    std::fs::remove_dir_all(&work).ok();
}

#[test]
fn off_loopback_the_page_needs_a_token() {
    let work = std::env::temp_dir().join(format!("terrain_nav_teach_token_{}", std::process::id()));
    std::fs::create_dir_all(&work).unwrap();
    let mut g = RosGraph::start(&work).unwrap();
    let port = free_port();
    let bind = format!("_bind:=0.0.0.0:{port}");
    g.spawn("open", "rosrun", &["terrain_nav", "terrain_teach", &bind]).unwrap();
    g.wait_until(Duration::from_secs(60), "the refusal", || g.log_of("open").contains("not starting")).unwrap();
    assert!(g.log_of("open").contains("refusing to serve on 0.0.0.0"), "{}", g.log_of("open"));
    // With a token it serves off the loopback (on a fresh port: the refused node bound none).
    let page = start_teach_on(&mut g, "0.0.0.0", &["_token:=s3cret"], |page| state_status(page).is_some());
    assert_eq!(state_status(&page), Some(401), "no token, no page");
    assert!(ureq::get(&format!("{page}/api/state?token=s3cret")).call().is_ok());
    assert!(ureq::get(&format!("{page}/api/state")).set("X-Terrain-Token", "s3cret").call().is_ok());
    // Strokes for a frame that is not there are refused.
    let err = ureq::post(&format!("{page}/api/strokes/1?token=s3cret")).send_bytes(&[1, 2, 1]).unwrap_err();
    assert!(matches!(err, ureq::Error::Status(404, _)), "no frame 1 on a page without frames: {err}");
    drop(g);
    std::fs::remove_dir_all(&work).ok();
}

/// A mono8 PNG from the page's API, as bytes.
fn get_png(url: &str) -> Vec<u8> {
    let mut bytes = Vec::new();
    std::io::Read::read_to_end(&mut ureq::get(url).call().unwrap().into_reader(), &mut bytes).unwrap();
    image::load_from_memory(&bytes).unwrap().into_luma8().into_raw()
}

/// Standard base64 (the WebDriver screenshot).
fn base64_decode(s: &str) -> Vec<u8> {
    use base64::Engine;
    base64::engine::general_purpose::STANDARD.decode(s).expect("WebDriver sends standard base64")
}
