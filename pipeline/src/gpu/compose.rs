//! A tiny WGSL composer: named modules, `// #import NAME` includes (depth first, each module
//! once), and `// #if FLAG` / `// #if !FLAG` / `// #else` / `// #endif` blocks resolved
//! against a stage's flags. Composed source keeps a line map back to (module, line) so that
//! shader errors name the file that has the mistake.

use std::collections::BTreeMap;

#[derive(Clone, Debug, Default)]
pub struct ShaderLibrary {
    modules: BTreeMap<String, String>,
    /// Flags true in every module composed from this library, beside each stage's own: what
    /// the resources hold (a scene's environment) rather than what a stage was told.
    flags: Vec<String>,
}

/// Composed WGSL plus, for each output line, the module and 1-based line it came from.
#[derive(Clone, Debug, Default)]
pub struct Composed {
    pub source: String,
    pub lines: Vec<(String, usize)>,
}

impl Composed {
    pub fn push_text(&mut self, origin: &str, text: &str) {
        for (i, l) in text.lines().enumerate() {
            self.source.push_str(l);
            self.source.push('\n');
            self.lines.push((origin.to_string(), i + 1));
        }
    }

    /// "module:line" of a 1-based line of the composed source.
    pub fn origin(&self, line: usize) -> String {
        match line.checked_sub(1).and_then(|i| self.lines.get(i)) {
            Some((m, l)) => format!("{m}:{l}"),
            None => format!("line {line}"),
        }
    }
}

enum Directive<'a> {
    Import(&'a str),
    If(&'a str, bool),
    Else,
    Endif,
}

fn directive(line: &str) -> Option<Directive<'_>> {
    let t = line.trim();
    let rest = t.strip_prefix("//")?.trim_start().strip_prefix('#')?;
    let mut parts = rest.split_whitespace();
    match parts.next()? {
        "import" => parts.next().map(Directive::Import),
        "if" => parts.next().map(|f| match f.strip_prefix('!') {
            Some(n) => Directive::If(n, false),
            None => Directive::If(f, true),
        }),
        "else" => Some(Directive::Else),
        "endif" => Some(Directive::Endif),
        _ => None,
    }
}

impl ShaderLibrary {
    pub fn new() -> Self {
        Self::default()
    }

    pub fn add(&mut self, name: &str, source: impl Into<String>) {
        self.modules.insert(name.to_string(), source.into());
    }

    pub fn get(&self, name: &str) -> Option<&str> {
        self.modules.get(name).map(|s| s.as_str())
    }

    pub fn names(&self) -> impl Iterator<Item = &str> {
        self.modules.keys().map(|s| s.as_str())
    }

    pub fn merge(&mut self, other: &ShaderLibrary) {
        for (k, v) in &other.modules {
            self.modules.insert(k.clone(), v.clone());
        }
        for f in &other.flags {
            self.set_flag(f);
        }
    }

    /// Turn `// #if NAME` on in every module this library composes.
    pub fn set_flag(&mut self, name: &str) {
        if !self.flags.iter().any(|f| f == name) {
            self.flags.push(name.to_string());
        }
    }

    /// The flags [`set_flag`](Self::set_flag) turned on.
    pub fn flags(&self) -> &[String] {
        &self.flags
    }

    /// A stage's flags with the library's.
    fn with_flags<'a>(&'a self, flags: &[&'a str]) -> Vec<&'a str> {
        let mut all = flags.to_vec();
        all.extend(self.flags.iter().map(String::as_str));
        all
    }

    /// Compose module `root` with everything it imports; `flags` (with the library's own)
    /// are the names that are true.
    pub fn compose(&self, root: &str, flags: &[&str]) -> Result<Composed, String> {
        let flags = &self.with_flags(flags)[..];
        let mut out = Composed::default();
        let mut done = Vec::new();
        let mut stack = Vec::new();
        self.emit(root, flags, &mut out, &mut done, &mut stack)?;
        Ok(out)
    }

    /// Compose free-standing source (named `origin` in the line map) against this library.
    pub fn compose_source(
        &self,
        origin: &str,
        source: &str,
        flags: &[&str],
    ) -> Result<Composed, String> {
        let flags = &self.with_flags(flags)[..];
        let mut out = Composed::default();
        let mut done = Vec::new();
        let mut stack = vec![origin.to_string()];
        self.emit_text(origin, source, flags, &mut out, &mut done, &mut stack)?;
        Ok(out)
    }

    fn emit(
        &self,
        name: &str,
        flags: &[&str],
        out: &mut Composed,
        done: &mut Vec<String>,
        stack: &mut Vec<String>,
    ) -> Result<(), String> {
        if done.iter().any(|d| d == name) {
            return Ok(());
        }
        if stack.iter().any(|s| s == name) {
            return Err(format!("import cycle: {} -> {name}", stack.join(" -> ")));
        }
        let src = self.get(name).ok_or_else(|| {
            format!(
                "unknown WGSL module '{name}' (imported by {}; known: {})",
                stack.last().map(|s| s.as_str()).unwrap_or("the stage"),
                self.names().collect::<Vec<_>>().join(", ")
            )
        })?;
        stack.push(name.to_string());
        self.emit_text(name, src, flags, out, done, stack)?;
        stack.pop();
        done.push(name.to_string());
        Ok(())
    }

    fn emit_text(
        &self,
        name: &str,
        src: &str,
        flags: &[&str],
        out: &mut Composed,
        done: &mut Vec<String>,
        stack: &mut Vec<String>,
    ) -> Result<(), String> {
        // (active, this branch taken) per open #if.
        let mut conds: Vec<(bool, bool)> = Vec::new();
        let active = |c: &[(bool, bool)]| c.iter().all(|(a, _)| *a);
        let mut body = Composed::default();
        for (i, line) in src.lines().enumerate() {
            match directive(line) {
                Some(Directive::If(f, want)) => {
                    let v = flags.contains(&f) == want;
                    conds.push((v, v));
                }
                Some(Directive::Else) => {
                    let Some(c) = conds.last_mut() else {
                        return Err(format!("{name}:{}: #else without #if", i + 1));
                    };
                    c.0 = !c.1;
                }
                Some(Directive::Endif) => {
                    let closed = conds.pop();
                    if closed.is_none() {
                        return Err(format!("{name}:{}: #endif without #if", i + 1));
                    }
                }
                Some(Directive::Import(m)) if active(&conds) => {
                    // Imports go before this module's text.
                    self.emit(m, flags, out, done, stack)?;
                }
                _ if active(&conds) => {
                    body.source.push_str(line);
                    body.source.push('\n');
                    body.lines.push((name.to_string(), i + 1));
                }
                _ => {}
            }
        }
        if !conds.is_empty() {
            return Err(format!("{name}: {} #if without #endif", conds.len()));
        }
        out.source.push_str(&body.source);
        out.lines.extend(body.lines);
        Ok(())
    }
}

/// Parse and validate WGSL with naga; errors name the module and line (through `composed`).
pub fn validate_wgsl(composed: &Composed) -> Result<wgpu::naga::Module, String> {
    use wgpu::naga;
    let module = naga::front::wgsl::parse_str(&composed.source).map_err(|e| {
        let loc = e
            .location(&composed.source)
            .map(|l| composed.origin(l.line_number as usize))
            .unwrap_or_default();
        format!("{loc}: {}", e.emit_to_string(&composed.source))
    })?;
    let mut v = naga::valid::Validator::new(
        naga::valid::ValidationFlags::all(),
        naga::valid::Capabilities::all(),
    );
    v.validate(&module).map_err(|e| {
        let loc = e
            .location(&composed.source)
            .map(|l| composed.origin(l.line_number as usize))
            .unwrap_or_default();
        format!("{loc}: {}", e.emit_to_string(&composed.source))
    })?;
    Ok(module)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn imports_once_and_flags() {
        let mut lib = ShaderLibrary::new();
        lib.add("a", "fn a() {}\n");
        lib.add("b", "// #import a\nfn b() { a(); }\n");
        lib.add("c", "// #import a\n// #import b\n// #if X\nconst X1: u32 = 1u;\n// #else\nconst X0: u32 = 0u;\n// #endif\n// #if !X\nconst NX: u32 = 0u;\n// #endif\n");
        let c = lib.compose("c", &["X"]).unwrap();
        assert_eq!(c.source.matches("fn a()").count(), 1);
        assert!(c.source.contains("X1") && !c.source.contains("X0") && !c.source.contains("NX"));
        assert!(c.source.find("fn a()").unwrap() < c.source.find("fn b()").unwrap());
        let c = lib.compose("c", &[]).unwrap();
        assert!(!c.source.contains("X1") && c.source.contains("X0") && c.source.contains("NX"));
        assert!(lib
            .compose("nope", &[])
            .unwrap_err()
            .contains("unknown WGSL module 'nope'"));
        lib.add("cyc1", "// #import cyc2\n");
        lib.add("cyc2", "// #import cyc1\n");
        assert!(lib.compose("cyc1", &[]).unwrap_err().contains("cycle"));
    }
}
