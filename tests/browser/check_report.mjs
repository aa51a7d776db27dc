// Load a springride HTML report in headless chromium and check it as a reader would see it.
//
// usage: node check_report.mjs REPORT.html SCREENSHOT.png FIGURE_ID...
//
// Checks: the page loads with no console error and no uncaught exception; every FIGURE_ID is a
// <figure> with an inline <svg> whose data marks (elements with class `data`) number > 0 and are
// drawn (non-zero bounding box); every text in an SVG is at least 11 px; no legend (class
// `legend`) overlaps its plot area (class `plot-area`). Prints a JSON summary on stdout and
// writes a full-page screenshot. Exit 0 when every check passes, 1 otherwise (reasons on stderr).
import { chromium } from "playwright-core";
import { pathToFileURL } from "node:url";
import path from "node:path";

const [report, screenshot, ...figures] = process.argv.slice(2);
if (!report || !screenshot) {
  console.error("usage: node check_report.mjs REPORT.html SCREENSHOT.png FIGURE_ID...");
  process.exit(2);
}
const executablePath = process.env.CHROMIUM || "/usr/bin/chromium";
const browser = await chromium.launch({
  executablePath,
  headless: true,
  args: ["--no-sandbox", "--disable-gpu"],
});
const problems = [];
try {
  const page = await browser.newPage({ viewport: { width: 1100, height: 900 } });
  page.on("console", (m) => {
    if (m.type() === "error") problems.push(`console error: ${m.text()}`);
  });
  page.on("pageerror", (e) => problems.push(`page error: ${e.message}`));
  page.on("requestfailed", (r) => problems.push(`request failed: ${r.url()}`));
  // Self-contained: any network request other than the file itself is a failure.
  await page.route("**/*", (route) =>
    route.request().url().startsWith("file:") ? route.continue() : route.abort(),
  );
  await page.goto(pathToFileURL(path.resolve(report)).href, { waitUntil: "load" });
  const result = await page.evaluate((ids) => {
    const out = { figures: {}, small_text: [], legend_overlaps: [] };
    for (const id of ids) {
      const fig = document.getElementById(id);
      if (!fig || fig.tagName !== "FIGURE") {
        out.figures[id] = { present: false };
        continue;
      }
      const svg = fig.querySelector("svg");
      const marks = svg ? [...svg.querySelectorAll(".data")] : [];
      const drawn = marks.filter((m) => {
        const b = m.getBBox();
        return b.width > 0 || b.height > 0;
      });
      out.figures[id] = {
        present: true,
        svg: !!svg,
        data_marks: marks.length,
        drawn_marks: drawn.length,
        caption: (fig.querySelector("figcaption") || {}).textContent || "",
      };
    }
    for (const t of document.querySelectorAll("svg text")) {
      const px = parseFloat(getComputedStyle(t).fontSize);
      if (px < 11) out.small_text.push(`${t.textContent} (${px}px)`);
    }
    for (const svg of document.querySelectorAll("svg")) {
      const area = svg.querySelector(".plot-area");
      if (!area) continue;
      const a = area.getBoundingClientRect();
      for (const lg of svg.querySelectorAll(".legend")) {
        const l = lg.getBoundingClientRect();
        const overlap = l.left < a.right && l.right > a.left && l.top < a.bottom && l.bottom > a.top;
        if (overlap) out.legend_overlaps.push(svg.closest("figure")?.id || "?");
      }
    }
    out.title = document.title;
    return out;
  }, figures);
  for (const [id, f] of Object.entries(result.figures)) {
    if (!f.present) problems.push(`figure #${id} missing`);
    else if (!f.svg) problems.push(`figure #${id} has no svg`);
    else if (f.drawn_marks === 0) problems.push(`figure #${id} has no drawn data (${f.data_marks} marks)`);
  }
  if (result.small_text.length) problems.push(`text under 11 px: ${result.small_text.slice(0, 5).join(", ")}`);
  if (result.legend_overlaps.length) problems.push(`legend over the data in ${result.legend_overlaps.join(", ")}`);
  await page.screenshot({ path: screenshot, fullPage: true });
  await page.emulateMedia({ media: "print" });
  console.log(JSON.stringify(result));
} finally {
  await browser.close();
}
if (problems.length) {
  for (const p of problems) console.error(p);
  process.exit(1);
}
