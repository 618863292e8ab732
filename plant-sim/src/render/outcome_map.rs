//! The ride-through map: operating points against events, one cell per run.

use super::*;

// ----- ride-through map --------------------------------------------------------

/// A ride-through map: operating points (rows) against events (columns),
/// each cell one outcome (`plant-sim ride-through-map`).
#[derive(Clone, Debug, PartialEq)]
pub struct OutcomeMap {
    /// Figure file stem.
    pub id: String,
    /// Title.
    pub title: String,
    /// Row labels (operating points), top to bottom.
    pub rows: Vec<String>,
    /// Column labels: `(group, severity)`, left to right.
    pub columns: Vec<(String, String)>,
    /// `cells[row][column]`; `None`: not a case (the event does not apply).
    pub cells: Vec<Vec<Option<crate::envelope::Outcome>>>,
}

/// The colour of an outcome (Okabe–Ito: bluish green, sky blue, orange,
/// vermillion, reddish purple; grey for a limited steady state).
pub fn outcome_colour(o: crate::envelope::Outcome) -> RGBColor {
    use crate::envelope::Outcome;
    match o {
        Outcome::RiddenThrough => RGBColor(0, 158, 115),
        Outcome::Restarted => RGBColor(86, 180, 233),
        Outcome::Slipped => RGBColor(230, 159, 0),
        Outcome::Tripped => RGBColor(213, 94, 0),
        Outcome::NotRecovered => RGBColor(204, 121, 167),
        Outcome::LimitedSteadyState => RGBColor(190, 190, 190),
    }
}

pub(super) const MAP_CELL_W: i32 = 150;
pub(super) const MAP_CELL_H: i32 = 64;
pub(super) const MAP_ROW_LABEL_W: i32 = 300;
pub(super) const MAP_HEADER_H: i32 = 150;
pub(super) const MAP_LEGEND_H: i32 = 90;

pub(super) struct MapPainter<'a> {
    pub(super) map: &'a OutcomeMap,
}

impl Painter for MapPainter<'_> {
    fn size(&self) -> (u32, u32) {
        let w = MAP_ROW_LABEL_W + MAP_CELL_W * self.map.columns.len() as i32 + 40;
        let h = TITLE_PX as i32
            + MAP_HEADER_H
            + MAP_CELL_H * self.map.rows.len() as i32
            + MAP_LEGEND_H
            + 20;
        (w.max(1400) as u32, h as u32)
    }

    fn paint<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), PlotError> {
        use crate::envelope::Outcome;
        root.fill(&WHITE).map_err(err)?;
        draw_title(root, &self.map.title)?;
        let top = TITLE_PX as i32 + MAP_HEADER_H;
        let left = MAP_ROW_LABEL_W;
        let label = font(TICK_FONT - 6);
        let centred = |f: TextStyle<'static>| f.pos(Pos::new(HPos::Center, VPos::Center));
        // Column headers: the group above its run of columns, the severity
        // above each.
        let mut c0 = 0;
        while c0 < self.map.columns.len() {
            let group = &self.map.columns[c0].0;
            let mut c1 = c0;
            while c1 + 1 < self.map.columns.len() && &self.map.columns[c1 + 1].0 == group {
                c1 += 1;
            }
            let x0 = left + MAP_CELL_W * c0 as i32;
            let x1 = left + MAP_CELL_W * (c1 as i32 + 1);
            root.draw(&Text::new(
                group.clone(),
                ((x0 + x1) / 2, top - MAP_HEADER_H + 30),
                centred(font(LABEL_FONT - 4)),
            ))
            .map_err(err)?;
            root.draw(&PathElement::new(
                vec![
                    (x0 + 6, top - MAP_HEADER_H + 56),
                    (x1 - 6, top - MAP_HEADER_H + 56),
                ],
                GUIDE.stroke_width(2),
            ))
            .map_err(err)?;
            c0 = c1 + 1;
        }
        for (c, (_, sev)) in self.map.columns.iter().enumerate() {
            let x = left + MAP_CELL_W * c as i32 + MAP_CELL_W / 2;
            // Two lines at most: split a long severity at its last space.
            let (a, b) = match sev.rfind(' ') {
                Some(i) if sev.len() > 9 => (&sev[..i], &sev[i + 1..]),
                _ => (sev.as_str(), ""),
            };
            root.draw(&Text::new(
                a.to_owned(),
                (x, top - 62),
                centred(label.clone()),
            ))
            .map_err(err)?;
            if !b.is_empty() {
                root.draw(&Text::new(
                    b.to_owned(),
                    (x, top - 28),
                    centred(label.clone()),
                ))
                .map_err(err)?;
            }
        }
        for (r, row) in self.map.rows.iter().enumerate() {
            let y = top + MAP_CELL_H * r as i32;
            root.draw(&Text::new(
                row.clone(),
                (left - 14, y + MAP_CELL_H / 2),
                label.clone().pos(Pos::new(HPos::Right, VPos::Center)),
            ))
            .map_err(err)?;
            for (c, cell) in self.map.cells[r].iter().enumerate() {
                let x = left + MAP_CELL_W * c as i32;
                let rect = [(x + 2, y + 2), (x + MAP_CELL_W - 2, y + MAP_CELL_H - 2)];
                match cell {
                    Some(o) => root
                        .draw(&Rectangle::new(rect, outcome_colour(*o).filled()))
                        .map_err(err)?,
                    None => root
                        .draw(&Rectangle::new(rect, BOLD_LINE.stroke_width(1)))
                        .map_err(err)?,
                }
            }
        }
        // Legend.
        let y = top + MAP_CELL_H * self.map.rows.len() as i32 + MAP_LEGEND_H / 2;
        let mut x = 40;
        for o in Outcome::ALL {
            root.draw(&Rectangle::new(
                [(x, y - 16), (x + 40, y + 16)],
                outcome_colour(o).filled(),
            ))
            .map_err(err)?;
            let name = o.name().replace('_', " ");
            root.draw(&Text::new(
                name.clone(),
                (x + 52, y),
                font(LEGEND_FONT - 6).pos(Pos::new(HPos::Left, VPos::Center)),
            ))
            .map_err(err)?;
            x += 52 + rich_width(root, &name, LEGEND_FONT - 6, false) + 40;
        }
        Ok(())
    }
}

/// Draws `map` as `DIR/ID.png` and `DIR/ID.svg`; returns the paths.
pub fn draw_outcome_map(map: &OutcomeMap, dir: &Path) -> Result<Vec<PathBuf>, PlotError> {
    let mut out = Vec::new();
    for ext in ["png", "svg"] {
        let path = dir.join(format!("{}.{ext}", map.id));
        render(&path, &MapPainter { map }).map_err(|e| e.at(&path))?;
        out.push(path);
    }
    Ok(out)
}
