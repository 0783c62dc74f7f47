//! The keyboard map: what a pressed key asks for and which way the held keys move. Pure
//! functions of winit key codes (physical positions, so WASD stays WASD on any layout), so
//! the map is tested without a window.

use super::camera::MoveInput;
use std::collections::HashSet;
use winit::keyboard::KeyCode;

/// Stops of exposure one `[` or `]` press changes.
pub const EXPOSURE_STEP: f32 = 0.5;

/// What a key press asks for.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum KeyAction {
    /// Esc.
    Quit,
    /// Shift + `+`/`−` (or keypad): speed steps, see `FreeCamera::change_speed`.
    Speed(f32),
    /// `+`/`−` (or keypad): PCA terms.
    Terms(i32),
    /// M: radiance → clusters → error.
    NextMode,
    /// C: the cluster view on or off (back to radiance).
    ToggleClusters,
    /// `[`/`]`: stops of exposure.
    Exposure(f32),
    /// F11.
    ToggleFullscreen,
    /// P or F12.
    Screenshot,
}

/// The action of pressing `code` (`shift` held); `None` for keys that only move (held) or do
/// nothing. `repeat`: an auto-repeated press, which only the `+`/`−` keys act on.
pub fn key_action(code: KeyCode, shift: bool, repeat: bool) -> Option<KeyAction> {
    let sign = match code {
        KeyCode::Equal | KeyCode::NumpadAdd => Some(1),
        KeyCode::Minus | KeyCode::NumpadSubtract => Some(-1),
        _ => None,
    };
    if let Some(sign) = sign {
        return Some(if shift {
            KeyAction::Speed(sign as f32)
        } else {
            KeyAction::Terms(sign)
        });
    }
    if repeat {
        return None;
    }
    Some(match code {
        KeyCode::Escape => KeyAction::Quit,
        KeyCode::KeyM => KeyAction::NextMode,
        KeyCode::KeyC => KeyAction::ToggleClusters,
        KeyCode::BracketLeft => KeyAction::Exposure(-EXPOSURE_STEP),
        KeyCode::BracketRight => KeyAction::Exposure(EXPOSURE_STEP),
        KeyCode::F11 => KeyAction::ToggleFullscreen,
        KeyCode::KeyP | KeyCode::F12 => KeyAction::Screenshot,
        _ => return None,
    })
}

/// The movement the `held` keys ask for: W/S or ↑/↓ forward, D/A or →/← right, E or Space
/// up, Q down; opposite keys cancel.
pub fn movement(held: &HashSet<KeyCode>) -> MoveInput {
    let axis = |plus: &[KeyCode], minus: &[KeyCode]| {
        let any = |keys: &[KeyCode]| keys.iter().any(|k| held.contains(k));
        f32::from(u8::from(any(plus))) - f32::from(u8::from(any(minus)))
    };
    MoveInput {
        forward: axis(
            &[KeyCode::KeyW, KeyCode::ArrowUp],
            &[KeyCode::KeyS, KeyCode::ArrowDown],
        ),
        right: axis(
            &[KeyCode::KeyD, KeyCode::ArrowRight],
            &[KeyCode::KeyA, KeyCode::ArrowLeft],
        ),
        up: axis(&[KeyCode::KeyE, KeyCode::Space], &[KeyCode::KeyQ]),
    }
}
