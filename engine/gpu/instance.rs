//! The Vulkan instance, the validation layer and the counter of its messages.

use super::error::{vk_error, NoDevice};
use anyhow::{bail, Context, Result};
use ash::{ext, khr, vk};
use std::ffi::{c_char, c_void, CStr};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

const VALIDATION_LAYER: &CStr = c"VK_LAYER_KHRONOS_validation";
/// Validation messages kept verbatim in [`Diagnostics`] (all are counted and logged).
const KEPT_MESSAGES: usize = 16;

/// Whether the Khronos validation layer is loaded.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Validation {
    /// Not loaded (release builds by default: the layer costs CPU time on every call).
    Off,
    /// Loaded when installed; a warning when it is not.
    IfAvailable,
    /// Loaded, or instance creation fails (tests: a silent skip would hide every message).
    Required,
}

/// How to create the [`Instance`].
#[derive(Clone, Debug)]
pub struct InstanceDesc {
    /// Validation layer policy. Default: `IfAvailable` in debug builds, `Off` in release.
    pub validation: Validation,
    /// Also run the layer's synchronization validation (hazards between commands). Slower.
    /// Default: off.
    pub sync_validation: bool,
    /// The windowing system's display when the instance will present to a window: enables
    /// `VK_KHR_surface` and that platform's surface extension (and, on devices made from this
    /// instance, `VK_KHR_swapchain`). Default `None`: headless, so compression, offscreen
    /// rendering and tests need no display and no surface extension.
    pub display: Option<raw_window_handle::RawDisplayHandle>,
}

impl Default for InstanceDesc {
    fn default() -> Self {
        Self {
            validation: if cfg!(debug_assertions) {
                Validation::IfAvailable
            } else {
                Validation::Off
            },
            sync_validation: false,
            display: None,
        }
    }
}

impl InstanceDesc {
    /// The defaults, overridden by `SLFVK_VALIDATION` = `0` | `1` | `required` | `sync`
    /// (`sync` means required plus synchronization validation).
    pub fn from_env() -> Result<Self> {
        let mut desc = Self::default();
        if let Ok(value) = std::env::var("SLFVK_VALIDATION") {
            match value.as_str() {
                "0" | "off" => desc.validation = Validation::Off,
                "1" | "on" => desc.validation = Validation::IfAvailable,
                "required" => desc.validation = Validation::Required,
                "sync" => {
                    desc.validation = Validation::Required;
                    desc.sync_validation = true;
                }
                other => bail!("SLFVK_VALIDATION={other:?} is not one of 0, 1, required, sync"),
            }
        }
        Ok(desc)
    }
}

/// What the validation layer and the allocator reported. Shared by the instance and every
/// device made from it, and kept alive by whoever holds it, so tests read it after teardown
/// (the layer reports leaked objects only when the device is destroyed).
#[derive(Debug, Default)]
pub struct Diagnostics {
    validation_messages: AtomicU64,
    leaked_allocations: AtomicU64,
    kept: Mutex<Vec<String>>,
}

impl Diagnostics {
    /// Validation-layer warnings and errors so far.
    pub fn validation_messages(&self) -> u64 {
        self.validation_messages.load(Ordering::SeqCst)
    }

    /// Allocations still live when a device was destroyed.
    pub fn leaked_allocations(&self) -> u64 {
        self.leaked_allocations.load(Ordering::SeqCst)
    }

    /// The first messages, verbatim (validation messages and leak reports).
    pub fn messages(&self) -> Vec<String> {
        self.kept.lock().map(|m| m.clone()).unwrap_or_default()
    }

    /// `Ok` when nothing was reported; otherwise an error quoting what was.
    pub fn check_clean(&self) -> Result<()> {
        let (messages, leaks) = (self.validation_messages(), self.leaked_allocations());
        if messages == 0 && leaks == 0 {
            return Ok(());
        }
        bail!(
            "{messages} validation message(s), {leaks} leaked allocation(s):\n{}",
            self.messages().join("\n")
        )
    }

    pub(crate) fn record_leak(&self, what: String) {
        self.leaked_allocations.fetch_add(1, Ordering::SeqCst);
        log::error!("{what}");
        self.keep(what);
    }

    fn record_validation(&self, message: String) {
        self.validation_messages.fetch_add(1, Ordering::SeqCst);
        self.keep(message);
    }

    fn keep(&self, message: String) {
        if let Ok(mut kept) = self.kept.lock() {
            if kept.len() < KEPT_MESSAGES {
                kept.push(message);
            }
        }
    }
}

/// A Vulkan instance with `VK_EXT_debug_utils` (when available) and, by policy, validation.
pub struct Instance {
    /// The loader library, loaded for as long as the instance lives (surfaces are created
    /// through it).
    pub(crate) entry: ash::Entry,
    pub(crate) raw: ash::Instance,
    /// `VK_KHR_surface`, present when [`InstanceDesc::display`] asked for a window.
    pub(crate) surface: Option<khr::surface::Instance>,
    pub(crate) debug_utils: Option<ext::debug_utils::Instance>,
    messenger: vk::DebugUtilsMessengerEXT,
    validation_enabled: bool,
    diagnostics: Arc<Diagnostics>,
    /// Whether slfvk created the VkInstance (and so destroys it); `false` for a host's
    /// instance wrapped by [`Instance::from_host`], of which only the messenger is slfvk's.
    owns_instance: bool,
}

impl Instance {
    /// Loads the Vulkan loader and creates an instance for API 1.3 (1.2 where the loader is
    /// older; devices below 1.2 are refused later).
    pub fn new(desc: &InstanceDesc) -> Result<Arc<Self>> {
        let (entry, loader_version) = load_entry()?;
        let support = LoaderSupport::query(&entry)?;
        let validation_enabled = support.validation_enabled(desc.validation)?;
        let diagnostics = Arc::new(Diagnostics::default());
        let mut messenger_info = messenger_info(&diagnostics);
        let app_info = vk::ApplicationInfo::default()
            .application_name(c"slfvk")
            .engine_name(c"slfvk")
            .api_version(loader_version.min(vk::API_VERSION_1_3));
        let layer_names = if validation_enabled {
            vec![VALIDATION_LAYER.as_ptr()]
        } else {
            vec![]
        };
        let extension_names = support.extension_names(desc.display)?;
        let sync_features = [vk::ValidationFeatureEnableEXT::SYNCHRONIZATION_VALIDATION];
        let mut validation_features =
            vk::ValidationFeaturesEXT::default().enabled_validation_features(&sync_features);
        let mut create_info = vk::InstanceCreateInfo::default()
            .application_info(&app_info)
            .enabled_layer_names(&layer_names)
            .enabled_extension_names(&extension_names);
        if support.has_debug_utils {
            create_info = create_info.push_next(&mut messenger_info);
        }
        if validation_enabled && desc.sync_validation {
            create_info = create_info.push_next(&mut validation_features);
        }
        // SAFETY: every pointer in create_info outlives the call; the callback's user data is
        // the Diagnostics, which this Instance keeps alive until the messenger is destroyed.
        let raw = unsafe { entry.create_instance(&create_info, None) }
            .map_err(instance_creation_error)?;
        let (debug_utils, messenger) = if support.has_debug_utils {
            // SAFETY: `raw` comes from `entry`; the messenger's user data is the Diagnostics,
            // kept alive by this Instance until the messenger is destroyed.
            let (loader, messenger) = unsafe { create_messenger(&entry, &raw, &messenger_info) }?;
            (Some(loader), messenger)
        } else {
            (None, vk::DebugUtilsMessengerEXT::null())
        };
        let surface = desc
            .display
            .map(|_| khr::surface::Instance::new(&entry, &raw));
        Ok(Arc::new(Self {
            entry,
            raw,
            surface,
            debug_utils,
            messenger,
            validation_enabled,
            diagnostics,
            owns_instance: true,
        }))
    }

    /// Wraps a host's instance without taking ownership: dropping the result never destroys
    /// `raw`. When the host enabled `VK_EXT_debug_utils` (`debug_utils`), slfvk adds a
    /// messenger of its own (destroyed with the result) that counts validation messages in
    /// [`Diagnostics`]; `validation_enabled` only reports whether the host loaded the layer.
    ///
    /// # Safety
    /// `raw` was created from `entry`, with `VK_EXT_debug_utils` enabled if `debug_utils`, and
    /// stays valid until the returned instance and every device made from it are dropped.
    pub unsafe fn from_host(
        entry: ash::Entry,
        raw: ash::Instance,
        debug_utils: bool,
        validation_enabled: bool,
    ) -> Result<Arc<Self>> {
        let diagnostics = Arc::new(Diagnostics::default());
        let (debug_utils, messenger) = if debug_utils {
            let loader = ext::debug_utils::Instance::new(&entry, &raw);
            let info = messenger_info(&diagnostics);
            // SAFETY: the caller enabled debug utils on this valid instance; the user data is
            // the Diagnostics this Instance keeps alive until the messenger is destroyed.
            let messenger = unsafe { loader.create_debug_utils_messenger(&info, None) }
                .map_err(vk_error)
                .context("vkCreateDebugUtilsMessengerEXT on the host's instance")?;
            (Some(loader), messenger)
        } else {
            (None, vk::DebugUtilsMessengerEXT::null())
        };
        Ok(Arc::new(Self {
            entry,
            raw,
            surface: None,
            debug_utils,
            messenger,
            validation_enabled,
            diagnostics,
            owns_instance: false,
        }))
    }

    /// Whether the validation layer is loaded.
    pub fn validation_enabled(&self) -> bool {
        self.validation_enabled
    }

    /// The message and leak counters shared by this instance and its devices.
    pub fn diagnostics(&self) -> Arc<Diagnostics> {
        self.diagnostics.clone()
    }
}

impl Drop for Instance {
    fn drop(&mut self) {
        // SAFETY: every device made from this instance holds an Arc to it, so none is left;
        // the messenger goes first because the instance owns it.
        unsafe {
            if let Some(loader) = &self.debug_utils {
                loader.destroy_debug_utils_messenger(self.messenger, None);
            }
            if self.owns_instance {
                self.raw.destroy_instance(None);
            }
        }
    }
}

/// The messenger slfvk installs: warnings and errors of every type, counted into `diagnostics`.
/// The system's Vulkan loader and the instance version it supports (1.2 or newer).
fn load_entry() -> Result<(ash::Entry, u32)> {
    // SAFETY: loading libvulkan runs its initialisers; the library is the system loader.
    let entry = unsafe { ash::Entry::load() }.map_err(|e| {
        NoDevice(format!(
            "cannot load the Vulkan loader (libvulkan.so.1: {e}): install libvulkan1 and a \
             driver (tools/setup.sh installs lavapipe)"
        ))
    })?;
    // SAFETY: plain queries on a loaded entry.
    let loader_version =
        unsafe { entry.try_enumerate_instance_version() }?.unwrap_or(vk::API_VERSION_1_0);
    if loader_version < vk::API_VERSION_1_2 {
        bail!(
            "the Vulkan loader supports API {}, slfvk needs 1.2 or newer",
            version_string(loader_version)
        );
    }
    Ok((entry, loader_version))
}

/// What the loader offers: the validation layer, `VK_EXT_debug_utils`, its extensions.
struct LoaderSupport {
    has_layer: bool,
    has_debug_utils: bool,
    extensions: Vec<vk::ExtensionProperties>,
}

impl LoaderSupport {
    fn query(entry: &ash::Entry) -> Result<Self> {
        // SAFETY: plain queries on a loaded entry.
        let layers = unsafe { entry.enumerate_instance_layer_properties() }?;
        // SAFETY: plain queries on a loaded entry.
        let extensions = unsafe { entry.enumerate_instance_extension_properties(None) }?;
        let has_layer = layers
            .iter()
            .any(|l| l.layer_name_as_c_str() == Ok(VALIDATION_LAYER));
        let has_debug_utils = extensions
            .iter()
            .any(|e| e.extension_name_as_c_str() == Ok(ext::debug_utils::NAME));
        Ok(Self {
            has_layer,
            has_debug_utils,
            extensions,
        })
    }

    /// Whether the layer is loaded under `policy`: an error when it is required and missing,
    /// or when it is to be loaded without `VK_EXT_debug_utils` to report through.
    fn validation_enabled(&self, policy: Validation) -> Result<bool> {
        let enabled = match policy {
            Validation::Off => false,
            Validation::IfAvailable if !self.has_layer => {
                log::warn!(
                    "validation layer {VALIDATION_LAYER:?} not installed; running without it \
                     (install vulkan-validationlayers)"
                );
                false
            }
            Validation::IfAvailable => true,
            Validation::Required if !self.has_layer => bail!(
                "validation layer {VALIDATION_LAYER:?} is required but not installed \
                 (install vulkan-validationlayers, or set SLFVK_VALIDATION=0)"
            ),
            Validation::Required => true,
        };
        if enabled && !self.has_debug_utils {
            bail!("the validation layer needs VK_EXT_debug_utils, which the loader lacks");
        }
        Ok(enabled)
    }

    /// The instance extensions to enable: `VK_EXT_debug_utils` where offered, and the surface
    /// extensions of `display` (an error naming the first the loader lacks).
    fn extension_names(
        &self,
        display: Option<raw_window_handle::RawDisplayHandle>,
    ) -> Result<Vec<*const c_char>> {
        let mut names = if self.has_debug_utils {
            vec![ext::debug_utils::NAME.as_ptr()]
        } else {
            vec![]
        };
        if let Some(display) = display {
            let surface_extensions = ash_window::enumerate_required_extensions(display)
                .map_err(vk_error)
                .context("the Vulkan surface extensions this display needs")?;
            for wanted in surface_extensions {
                // SAFETY: ash-window returns pointers to static NUL-terminated names.
                let name = unsafe { CStr::from_ptr(*wanted) };
                if !self
                    .extensions
                    .iter()
                    .any(|e| e.extension_name_as_c_str() == Ok(name))
                {
                    bail!(
                        "the Vulkan loader lacks {name:?}, needed to present to this window \
                         (run headless with --headless)"
                    );
                }
            }
            names.extend_from_slice(surface_extensions);
        }
        Ok(names)
    }
}

/// A `vkCreateInstance` failure; a missing driver is a [`NoDevice`] with what to install.
fn instance_creation_error(e: vk::Result) -> anyhow::Error {
    if e == vk::Result::ERROR_INCOMPATIBLE_DRIVER {
        NoDevice(
            "no Vulkan driver found (install mesa-vulkan-drivers for lavapipe, or a GPU \
             driver; VK_ICD_FILENAMES/VK_DRIVER_FILES may point elsewhere)"
                .into(),
        )
        .into()
    } else {
        vk_error(e).context("vkCreateInstance")
    }
}

/// The debug-utils loader and a messenger made from `info`.
///
/// # Safety
/// `raw` was created from `entry`, and the user data of `info` (the [`Diagnostics`] the
/// callback counts into) outlives the returned messenger.
unsafe fn create_messenger(
    entry: &ash::Entry,
    raw: &ash::Instance,
    info: &vk::DebugUtilsMessengerCreateInfoEXT,
) -> Result<(ext::debug_utils::Instance, vk::DebugUtilsMessengerEXT)> {
    let loader = ext::debug_utils::Instance::new(entry, raw);
    // SAFETY: valid instance (from the caller); the user data outlives the messenger.
    let messenger = unsafe { loader.create_debug_utils_messenger(info, None) }
        .map_err(vk_error)
        .context("vkCreateDebugUtilsMessengerEXT")?;
    Ok((loader, messenger))
}

fn messenger_info(diagnostics: &Arc<Diagnostics>) -> vk::DebugUtilsMessengerCreateInfoEXT<'static> {
    vk::DebugUtilsMessengerCreateInfoEXT::default()
        .message_severity(
            vk::DebugUtilsMessageSeverityFlagsEXT::WARNING
                | vk::DebugUtilsMessageSeverityFlagsEXT::ERROR,
        )
        .message_type(
            vk::DebugUtilsMessageTypeFlagsEXT::GENERAL
                | vk::DebugUtilsMessageTypeFlagsEXT::VALIDATION
                | vk::DebugUtilsMessageTypeFlagsEXT::PERFORMANCE,
        )
        .pfn_user_callback(Some(debug_callback))
        .user_data(Arc::as_ptr(diagnostics) as *mut c_void)
}

/// `major.minor.patch` of a packed Vulkan version.
pub(crate) fn version_string(v: u32) -> String {
    format!(
        "{}.{}.{}",
        vk::api_version_major(v),
        vk::api_version_minor(v),
        vk::api_version_patch(v)
    )
}

/// Logs every message; counts validation and performance warnings/errors in [`Diagnostics`].
unsafe extern "system" fn debug_callback(
    severity: vk::DebugUtilsMessageSeverityFlagsEXT,
    kind: vk::DebugUtilsMessageTypeFlagsEXT,
    data: *const vk::DebugUtilsMessengerCallbackDataEXT<'_>,
    user_data: *mut c_void,
) -> vk::Bool32 {
    // SAFETY: the layer passes valid callback data for the duration of the call.
    let message = unsafe { data.as_ref() }
        .and_then(|d| unsafe { d.message_as_c_str() })
        .map(|m| m.to_string_lossy().into_owned())
        .unwrap_or_default();
    let counted = kind.intersects(
        vk::DebugUtilsMessageTypeFlagsEXT::VALIDATION
            | vk::DebugUtilsMessageTypeFlagsEXT::PERFORMANCE,
    );
    if severity.contains(vk::DebugUtilsMessageSeverityFlagsEXT::ERROR) {
        log::error!("vulkan {kind:?}: {message}");
    } else {
        log::warn!("vulkan {kind:?}: {message}");
    }
    if counted {
        // SAFETY: user_data is the Diagnostics kept alive by the Instance (see Instance::new).
        if let Some(diagnostics) = unsafe { (user_data as *const Diagnostics).as_ref() } {
            diagnostics.record_validation(format!("[{severity:?} {kind:?}] {message}"));
        }
    }
    vk::FALSE
}
