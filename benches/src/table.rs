//! A free-form table: named columns, JSON cells; rendered as markdown or as a list of JSON objects.

use serde_json::{Map, Value, json};
use std::fmt::Write as _;

/// A titled table, with an optional caption under it.
pub struct Table {
    /// Heading.
    pub title: String,
    /// Column names (also the JSON keys).
    pub columns: Vec<String>,
    /// One `Vec` of cells per row, in column order.
    pub rows: Vec<Vec<Value>>,
    /// Free text under the table (what was timed).
    pub caption: Option<String>,
}

impl Table {
    /// An empty table with these columns.
    pub fn new(title: &str, columns: &[&str]) -> Self {
        Self {
            title: title.into(),
            columns: columns.iter().map(|c| (*c).to_owned()).collect(),
            rows: Vec::new(),
            caption: None,
        }
    }

    /// Appends a row.
    pub fn push(&mut self, row: Vec<Value>) {
        self.rows.push(row);
    }

    /// `{"title", "caption", "rows": [{column: cell}]}`.
    pub fn to_json(&self) -> Value {
        let rows: Vec<Value> = self
            .rows
            .iter()
            .map(|r| Value::Object(self.columns.iter().cloned().zip(r.iter().cloned()).collect::<Map<_, _>>()))
            .collect();
        json!({"title": self.title, "caption": self.caption, "rows": rows})
    }

    /// A markdown section.
    pub fn markdown(&self) -> String {
        let mut s = format!("## {}\n\n| {} |\n|", self.title, self.columns.join(" | "));
        for i in 0..self.columns.len() {
            let text = self.rows.first().and_then(|r| r.get(i)).is_some_and(Value::is_string);
            s.push_str(if text { "---|" } else { "---:|" });
        }
        s.push('\n');
        for r in &self.rows {
            let cells: Vec<String> = r.iter().map(cell).collect();
            let _ = writeln!(s, "| {} |", cells.join(" | "));
        }
        if let Some(c) = &self.caption {
            let _ = write!(s, "\n{c}\n");
        }
        s
    }
}

/// A cell as text: numbers with precision to their size, null as `-`.
fn cell(v: &Value) -> String {
    match v {
        Value::Null => "-".into(),
        Value::String(s) => s.clone(),
        Value::Number(n) if n.is_f64() => {
            let x = n.as_f64().unwrap_or(f64::NAN);
            match x.abs() {
                a if a >= 100.0 => format!("{x:.0}"),
                a if a >= 10.0 => format!("{x:.1}"),
                _ => format!("{x:.2}"),
            }
        }
        other => other.to_string(),
    }
}
