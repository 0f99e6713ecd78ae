//! Indented XML text, one element per line: the writer both generators share.

pub(crate) struct XmlText {
    out: String,
    depth: usize,
}

impl XmlText {
    pub(crate) fn new() -> Self {
        Self { out: String::with_capacity(16 * 1024), depth: 0 }
    }

    pub(crate) fn line(&mut self, text: &str) {
        for _ in 0..self.depth {
            self.out.push_str("  ");
        }
        self.out.push_str(text);
        self.out.push('\n');
    }

    /// A line that opens an element: what follows is indented until [`Self::close`].
    pub(crate) fn open(&mut self, text: &str) {
        self.line(text);
        self.depth += 1;
    }

    pub(crate) fn close(&mut self, tag: &str) {
        self.depth -= 1;
        self.line(&format!("</{tag}>"));
    }

    pub(crate) fn finish(self) -> String {
        self.out
    }
}
