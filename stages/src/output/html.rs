//! Text into HTML: what the report's page and the sweep's page share.

/// `s` as HTML text or a double-quoted attribute value: `&`, `<`, `>` and
/// `"` as character references.
pub(crate) fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}
