//! The window: a winit event loop drawing one frame per redraw into the swapchain.
//!
//! It opens borderless fullscreen on the primary monitor when `ViewerDesc::fullscreen` says so
//! (else windowed at the desc's size), F11 toggling between the two; fullscreen also sizes and
//! places the window on the monitor, since without a window manager (Xvfb, a bare X server)
//! no one acts on the fullscreen request itself.
//!
//! The instance is created for the event loop's display (surface extensions only then), the
//! window and its swapchain in `resumed`. Errors inside event handlers are kept and end the
//! loop; a window or surface that cannot be made ends it with [`Outcome::NoWindow`], and the
//! caller runs headless. While the window is minimised (extent 0) nothing is drawn and the
//! loop waits for events instead of spinning.

use super::controls::{key_action, movement, KeyAction};
use super::paint::Painter;
use super::{
    mode_name, next_mode, start_view, validation_line, write_png, ViewState, ViewerDesc,
    ViewerInput,
};
use crate::gpu::{
    is_no_device, Device, Diagnostics, Format, ImageDesc, Instance, InstanceDesc, Readback,
    Recorder, Swapchain, SwapchainDesc,
};
use crate::render::raster::Mode;
use anyhow::{Context, Result};
use raw_window_handle::HasDisplayHandle;
use std::collections::HashSet;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::{Duration, Instant};
use winit::application::ApplicationHandler;
use winit::dpi::PhysicalSize;
use winit::event::{
    DeviceEvent, DeviceId, ElementState, KeyEvent, MouseButton, MouseScrollDelta, WindowEvent,
};
use winit::event_loop::{ActiveEventLoop, ControlFlow, EventLoop};
use winit::keyboard::{KeyCode, PhysicalKey};
use winit::monitor::MonitorHandle;
use winit::window::{Fullscreen, Window, WindowId};

/// How often the title's frame rate is refreshed.
const TITLE_INTERVAL: Duration = Duration::from_millis(500);
/// Longest time step the camera integrates (a stalled frame does not jump the camera).
const MAX_STEP_S: f32 = 0.1;

/// How the window run ended.
pub(super) enum Outcome {
    /// It ran; the report.
    Ran(String),
    /// No window could be opened; why (the caller runs headless).
    NoWindow(String),
}

/// Runs the viewer in a window until it is closed, Esc, or `desc.frames` frames.
pub(super) fn run(input: &ViewerInput<'_>, desc: &ViewerDesc) -> Result<Outcome> {
    let (event_loop, device) = match connect()? {
        Ok(connected) => connected,
        Err(reason) => return Ok(Outcome::NoWindow(reason)),
    };
    let diagnostics = device.diagnostics();
    let validation = device.instance_validation_enabled();
    let mut app = App::new(input, desc, device)?;
    event_loop
        .run_app(&mut app)
        .context("the window event loop")?;
    app.finish(validation, &diagnostics)
}

/// The event loop and a device whose instance can present to its display.
type Connection = (EventLoop<()>, Arc<Device>);

/// Connects to the window system and opens a device that can present to it; `Err(reason)`
/// when the window system cannot be reached or presented to (the caller runs headless).
/// Without any Vulkan device it fails (headless would too).
fn connect() -> Result<std::result::Result<Connection, String>> {
    let event_loop = match EventLoop::new() {
        Ok(event_loop) => event_loop,
        Err(e) => {
            let reason = format!("cannot connect to the window system ({e})");
            return Ok(Err(reason));
        }
    };
    let display = event_loop
        .display_handle()
        .map_err(|e| anyhow::anyhow!("the window system's display handle: {e}"))?
        .as_raw();
    let mut instance_desc = InstanceDesc::from_env()?;
    instance_desc.display = Some(display);
    let instance = match Instance::new(&instance_desc) {
        Ok(instance) => instance,
        // Without any device headless fails too: say that, not "no window".
        Err(e) if is_no_device(&e) => return Err(e),
        Err(e) => {
            let reason = format!("cannot present to this display ({e:#})");
            return Ok(Err(reason));
        }
    };
    let adapter = instance.choose_adapter()?;
    let device = Device::new(instance, &adapter)?;
    Ok(Ok((event_loop, device)))
}

/// What a redraw did.
enum Drawn {
    /// Nothing: no window, minimised, or no swapchain image to acquire.
    Skipped,
    /// A frame was presented, with the readback of it when a screenshot was asked for.
    Presented(Option<(Readback, ImageDesc)>),
}

/// The window and what draws into it.
struct Open {
    // Field order is drop order: the swapchain goes before its window.
    swapchain: Swapchain,
    painter: Painter,
    window: Arc<Window>,
}

struct App<'v, 'i> {
    input: &'v ViewerInput<'i>,
    desc: &'v ViewerDesc,
    device: Arc<Device>,
    view: ViewState,
    open: Option<Open>,
    held: HashSet<KeyCode>,
    shift: bool,
    looking: bool,
    fullscreen: bool,
    screenshot_requested: bool,
    frames: usize,
    /// From the window's opening to its closing.
    elapsed: Duration,
    /// Image count and format of the swapchain, noted when it is destroyed.
    swapchain_summary: String,
    started: Instant,
    last_step: Instant,
    /// Start and frame count of the current title interval.
    title_frames: (Instant, usize),
    fps: f64,
    /// Every swapchain extent used, in order (the resize test reads it).
    extents: Vec<[u32; 2]>,
    screenshots: Vec<PathBuf>,
    error: Option<anyhow::Error>,
    no_window: Option<String>,
    /// How the window opened, for the report: fullscreen on which monitor, or windowed.
    opened_as: String,
    /// The toggle test hook has fired.
    toggled: bool,
}

impl ApplicationHandler for App<'_, '_> {
    fn resumed(&mut self, event_loop: &ActiveEventLoop) {
        if self.open.is_some() || self.error.is_some() {
            return;
        }
        match self.open_window(event_loop) {
            Ok(open) => {
                self.extents.push(open.swapchain.extent());
                self.open = Some(open);
                self.started = Instant::now();
                self.last_step = self.started;
                self.title_frames = (self.started, 0);
            }
            Err(e) => {
                self.no_window = Some(format!("cannot open a window ({e:#})"));
                event_loop.exit();
            }
        }
    }

    fn window_event(&mut self, event_loop: &ActiveEventLoop, _id: WindowId, event: WindowEvent) {
        if let Err(e) = self.handle(event_loop, event) {
            self.error = Some(e);
            event_loop.exit();
        }
    }

    fn device_event(&mut self, _loop: &ActiveEventLoop, _id: DeviceId, event: DeviceEvent) {
        if let DeviceEvent::MouseMotion { delta } = event {
            if self.looking {
                self.view.camera.look(delta.0 as f32, delta.1 as f32);
            }
        }
    }

    fn exiting(&mut self, _event_loop: &ActiveEventLoop) {
        // Swapchain and surface go while the event loop's display connection still exists.
        if let Some(open) = self.open.take() {
            self.elapsed = self.started.elapsed();
            self.swapchain_summary = format!(
                "{} swapchain images of {:?}",
                open.swapchain.image_count(),
                open.swapchain.format()
            );
        }
    }

    fn about_to_wait(&mut self, event_loop: &ActiveEventLoop) {
        if self.input.stop.load(Ordering::SeqCst) {
            event_loop.exit();
            return;
        }
        match &self.open {
            Some(open) if open.swapchain.extent() != [0, 0] => {
                event_loop.set_control_flow(ControlFlow::Poll);
                open.window.request_redraw();
            }
            // Minimised: sleep until the next event (a resize) instead of spinning.
            _ => event_loop.set_control_flow(ControlFlow::Wait),
        }
    }
}

impl<'v, 'i> App<'v, 'i> {
    /// The state before the window opens: the scene's start view, nothing held or drawn.
    fn new(input: &'v ViewerInput<'i>, desc: &'v ViewerDesc, device: Arc<Device>) -> Result<Self> {
        Ok(App {
            input,
            desc,
            device,
            view: start_view(input)?,
            open: None,
            held: HashSet::new(),
            shift: false,
            looking: false,
            fullscreen: desc.fullscreen,
            screenshot_requested: false,
            frames: 0,
            elapsed: Duration::ZERO,
            swapchain_summary: String::new(),
            started: Instant::now(),
            last_step: Instant::now(),
            title_frames: (Instant::now(), 0),
            fps: 0.0,
            extents: Vec::new(),
            screenshots: Vec::new(),
            error: None,
            no_window: None,
            opened_as: String::new(),
            toggled: false,
        })
    }

    /// Ends the run once the loop has: the window and the device gone, then the error that
    /// ended it, or no window, or the report (frames, FPS, extents, screenshots, validation).
    fn finish(self, validation: bool, diagnostics: &Arc<Diagnostics>) -> Result<Outcome> {
        let App {
            open,
            frames,
            elapsed,
            swapchain_summary,
            extents,
            screenshots,
            error,
            no_window,
            device,
            opened_as,
            ..
        } = self;
        // `exiting` closed the window already; this covers a loop that ended without it.
        drop(open);
        drop(device);
        if let Some(e) = error {
            return Err(e);
        }
        if let Some(reason) = no_window {
            return Ok(Outcome::NoWindow(reason));
        }
        let mut report = String::new();
        writeln!(
            report,
            "window: {frames} frames presented in {:.2} s ({:.1} FPS), {swapchain_summary}",
            elapsed.as_secs_f64(),
            frames as f64 / elapsed.as_secs_f64().max(1e-9),
        )?;
        let extents: Vec<String> = extents.iter().map(|[w, h]| format!("{w}×{h}")).collect();
        writeln!(report, "swapchain extents: {}", extents.join(", "))?;
        writeln!(report, "window opened {opened_as}")?;
        for path in &screenshots {
            writeln!(report, "screenshot {}", path.display())?;
        }
        report.push_str(&validation_line(validation, diagnostics));
        Ok(Outcome::Ran(report))
    }
}

impl App<'_, '_> {
    fn open_window(&mut self, event_loop: &ActiveEventLoop) -> Result<Open> {
        let windowed = PhysicalSize::new(self.desc.width, self.desc.height);
        let mut attributes = Window::default_attributes()
            .with_title("slfvk")
            .with_inner_size(windowed);
        self.opened_as = format!("windowed at {}×{}", windowed.width, windowed.height);
        if self.fullscreen {
            let monitor = primary_monitor(event_loop);
            // The size and position as well as the request: without a window manager (Xvfb)
            // nothing acts on a fullscreen request, and the window still covers the screen.
            if let Some(monitor) = &monitor {
                let size = monitor.size();
                attributes = attributes
                    .with_inner_size(size)
                    .with_position(monitor.position());
            }
            self.opened_as = format!("fullscreen (borderless) on {}", describe(monitor.as_ref()));
            attributes = attributes.with_fullscreen(Some(Fullscreen::Borderless(monitor)));
        }
        let window = Arc::new(event_loop.create_window(attributes)?);
        let size = window.inner_size();
        let swapchain = Swapchain::new(
            &self.device,
            window.clone(),
            SwapchainDesc {
                vsync: self.desc.vsync,
                ..SwapchainDesc::new([size.width, size.height])
            },
        )?;
        let painter = Painter::new(&self.device, self.input, swapchain.format(), self.desc.msaa)?;
        self.opened_as = format!("{}, {}× MSAA", self.opened_as, painter.samples());
        Ok(Open {
            swapchain,
            painter,
            window,
        })
    }

    /// F11: borderless fullscreen on the window's monitor, or back to the windowed size.
    fn toggle_fullscreen(&mut self) {
        self.fullscreen = !self.fullscreen;
        let Some(open) = &self.open else {
            return;
        };
        if self.fullscreen {
            let monitor = open.window.current_monitor();
            if let Some(monitor) = &monitor {
                // As at opening: a display without a window manager gets the size too.
                let _ = open.window.request_inner_size(monitor.size());
            }
            open.window
                .set_fullscreen(Some(Fullscreen::Borderless(monitor)));
        } else {
            open.window.set_fullscreen(None);
            let windowed = PhysicalSize::new(self.desc.width, self.desc.height);
            let _ = open.window.request_inner_size(windowed);
        }
    }

    fn handle(&mut self, event_loop: &ActiveEventLoop, event: WindowEvent) -> Result<()> {
        match event {
            WindowEvent::CloseRequested => event_loop.exit(),
            WindowEvent::Resized(size) => {
                if let Some(open) = &mut self.open {
                    open.swapchain.resize([size.width, size.height])?;
                    self.extents.push(open.swapchain.extent());
                }
            }
            WindowEvent::ModifiersChanged(modifiers) => self.shift = modifiers.state().shift_key(),
            WindowEvent::KeyboardInput { event, .. } => self.key(event_loop, &event),
            WindowEvent::MouseInput { state, button, .. } => {
                if matches!(button, MouseButton::Right | MouseButton::Left) {
                    self.looking = state == ElementState::Pressed;
                }
            }
            WindowEvent::MouseWheel { delta, .. } => {
                let steps = match delta {
                    MouseScrollDelta::LineDelta(_, y) => y,
                    MouseScrollDelta::PixelDelta(p) => (p.y / 40.0) as f32,
                };
                self.view.camera.change_speed(steps);
            }
            WindowEvent::RedrawRequested => self.redraw(event_loop)?,
            _ => {}
        }
        Ok(())
    }

    fn key(&mut self, event_loop: &ActiveEventLoop, event: &KeyEvent) {
        let PhysicalKey::Code(code) = event.physical_key else {
            return;
        };
        if event.state == ElementState::Released {
            self.held.remove(&code);
            return;
        }
        self.held.insert(code);
        let Some(action) = key_action(code, self.shift, event.repeat) else {
            return;
        };
        match action {
            KeyAction::Quit => event_loop.exit(),
            KeyAction::Speed(steps) => self.view.camera.change_speed(steps),
            KeyAction::Terms(delta) => self.view.change_terms(delta),
            KeyAction::NextMode => self.view.mode = next_mode(self.view.mode),
            KeyAction::ToggleClusters => {
                self.view.mode = if self.view.mode == Mode::Clusters {
                    Mode::Radiance
                } else {
                    Mode::Clusters
                }
            }
            KeyAction::Exposure(stops) => self.view.exposure += stops,
            KeyAction::ToggleFullscreen => self.toggle_fullscreen(),
            KeyAction::Screenshot => self.screenshot_requested = true,
        }
    }

    /// Draws and presents one frame (and the screenshot asked for), after moving the camera
    /// by the time since the last one; nothing while minimised.
    fn redraw(&mut self, event_loop: &ActiveEventLoop) -> Result<()> {
        let now = Instant::now();
        let step = now
            .duration_since(self.last_step)
            .as_secs_f32()
            .min(MAX_STEP_S);
        self.last_step = now;
        let movement = movement(&self.held);
        self.view.camera.advance(movement, step);
        self.resize_hook()?;
        if self.desc.toggle_fullscreen_at == Some(self.frames) && !self.toggled {
            self.toggled = true;
            self.toggle_fullscreen();
        }
        // Read now, cleared only once a frame was drawn (a skipped frame keeps the request).
        let screenshot = self.screenshot_requested || self.desc.screenshot_at == Some(self.frames);
        let Drawn::Presented(shot) = self.present(screenshot)? else {
            return Ok(());
        };
        self.frames += 1;
        self.screenshot_requested = false;
        if let Some((readback, desc)) = shot {
            self.save_screenshot(readback.bytes()?, &desc)?;
        }
        self.update_title(now);
        if self.desc.frames.is_some_and(|n| self.frames >= n) {
            event_loop.exit();
        }
        Ok(())
    }

    /// Records and presents a frame of the current view, with a readback of it when
    /// `screenshot`.
    fn present(&mut self, screenshot: bool) -> Result<Drawn> {
        let Some(open) = &mut self.open else {
            return Ok(Drawn::Skipped);
        };
        if open.swapchain.is_stale() {
            let size = open.window.inner_size();
            open.swapchain.resize([size.width, size.height])?;
            self.extents.push(open.swapchain.extent());
        }
        let extent = open.swapchain.extent();
        if extent == [0, 0] {
            return Ok(Drawn::Skipped); // minimised
        }
        open.painter.prepare(extent)?;
        let mut recorder = Recorder::new(&self.device, "viewer frame")?;
        let Some(frame) = open.swapchain.acquire(&mut recorder)? else {
            return Ok(Drawn::Skipped);
        };
        open.painter
            .record(&mut recorder, frame.image(), &self.view)?;
        let shot = if screenshot {
            Some((
                recorder.readback_image(frame.image())?,
                *frame.image().desc(),
            ))
        } else {
            None
        };
        open.swapchain.present(recorder, frame)?;
        Ok(Drawn::Presented(shot))
    }

    /// Writes a presented frame's pixels (of image `desc`) as the next free screenshot PNG.
    fn save_screenshot(&mut self, mut pixels: Vec<u8>, desc: &ImageDesc) -> Result<()> {
        if matches!(desc.format, Format::Bgra8Srgb | Format::Bgra8Unorm) {
            for texel in pixels.chunks_exact_mut(4) {
                texel.swap(0, 2);
            }
        }
        let dir = self.desc.out.clone().unwrap_or_else(|| PathBuf::from("."));
        std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
        let path = free_screenshot_path(&dir)?;
        write_png(&path, desc.extent[0], desc.extent[1], &pixels)?;
        eprintln!("screenshot {}", path.display());
        self.screenshots.push(path);
        Ok(())
    }

    /// The resize test hook: at half of `--frames`, asks for `resize_to`.
    fn resize_hook(&mut self) -> Result<()> {
        let (Some(size), Some(frames), Some(open)) =
            (self.desc.resize_to, self.desc.frames, &self.open)
        else {
            return Ok(());
        };
        if self.frames == frames / 2 && !self.extents.contains(&size) {
            // `None`: the request is asynchronous; `Resized` follows.
            if let Some(applied) = open
                .window
                .request_inner_size(PhysicalSize::new(size[0], size[1]))
            {
                let open = self.open.as_mut().context("window")?;
                open.swapchain.resize([applied.width, applied.height])?;
                self.extents.push(open.swapchain.extent());
            }
        }
        Ok(())
    }

    fn update_title(&mut self, now: Instant) {
        let (since, count) = self.title_frames;
        let count = count + 1;
        let elapsed = now.duration_since(since);
        if elapsed < TITLE_INTERVAL {
            self.title_frames = (since, count);
            return;
        }
        self.fps = count as f64 / elapsed.as_secs_f64();
        self.title_frames = (now, 0);
        if let Some(open) = &self.open {
            let v = &self.view;
            open.window.set_title(&format!(
                "slfvk — {} — {:.1} FPS, {:.2} ms — {}/{} terms — {} — {:+.1} EV",
                self.input.scene.name,
                self.fps,
                1e3 / self.fps.max(1e-9),
                v.terms,
                v.max_terms,
                mode_name(v.mode),
                v.exposure
            ));
        }
    }
}

/// The primary monitor, else the first one the window system lists (Wayland names no
/// primary), else `None` (the window system's choice).
fn primary_monitor(event_loop: &ActiveEventLoop) -> Option<MonitorHandle> {
    event_loop
        .primary_monitor()
        .or_else(|| event_loop.available_monitors().next())
}

/// A monitor's name and size for the report.
fn describe(monitor: Option<&MonitorHandle>) -> String {
    match monitor {
        Some(m) => {
            let size = m.size();
            let name = m.name().unwrap_or_else(|| "an unnamed monitor".into());
            format!("{name} ({}×{})", size.width, size.height)
        }
        None => "the window system's monitor".into(),
    }
}

/// `dir/slfvk-screenshot-NNNN.png` with the smallest number not yet taken, so a later run
/// never overwrites an earlier run's screenshots.
fn free_screenshot_path(dir: &Path) -> Result<PathBuf> {
    (0..100_000)
        .map(|i| dir.join(format!("slfvk-screenshot-{i:04}.png")))
        .find(|path| !path.exists())
        .with_context(|| format!("{} holds 100 000 screenshots already", dir.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn screenshots_never_overwrite_an_earlier_run() {
        let dir = std::env::temp_dir().join(format!("slfvk-shots-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let first = free_screenshot_path(&dir).unwrap();
        assert!(first.ends_with("slfvk-screenshot-0000.png"));
        std::fs::write(&first, b"earlier run").unwrap();
        let next = free_screenshot_path(&dir).unwrap();
        assert!(next.ends_with("slfvk-screenshot-0001.png"));
        assert_eq!(std::fs::read(&first).unwrap(), b"earlier run");
        std::fs::remove_dir_all(&dir).ok();
    }
}
