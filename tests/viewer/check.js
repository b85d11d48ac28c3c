// Opens Foxglove Studio (the page served beside this file) in headless Chromium with playwright-core and
// reports what a person would see, as JSON lines: {"event": "listed"} once every topic of TOPICS_JSON is in
// the data source's list (with the topics found, the number on the Problems tab, the duration shown), then
// {"event": "done"} with a PNG (base64) of the Image panel's picture once it is drawn, and the page's errors.
//   node check.js URL TOPICS_JSON IMAGE_TOPIC TIMEOUT_MS
const { chromium } = require("playwright-core");

(async () => {
  const [url, topicsJson, imageTopic, timeoutMs] = process.argv.slice(2);
  const topics = JSON.parse(topicsJson);
  const timeout = Number(timeoutMs);
  const browser = await chromium.launch({
    executablePath: process.env.CHROMIUM || "/usr/bin/chromium",
    args: ["--no-sandbox", "--use-gl=swiftshader", "--enable-unsafe-swiftshader"],
  });
  const out = { topics: [], problems: null, errors: [], image: null, stage: "open" };
  const page = await browser.newPage({ viewport: { width: 1400, height: 900 } });
  try {
    page.on("pageerror", (e) => out.errors.push(String(e.message || e)));
    await page.goto(url);
    out.stage = "topics";
    await page.getByRole("tab", { name: /Topics/ }).click({ timeout });
    await page.waitForFunction((want) => want.every((t) => document.body.innerText.includes(t)), topics,
                               { timeout });
    for (const t of topics) {
      if ((await page.getByText(t, { exact: true }).count()) > 0) out.topics.push(t);
    }
    out.stage = "problems";
    const tab = await page.getByRole("tab", { name: /Problems/ }).innerText();
    const digits = tab.replace(/[^0-9]/g, "");
    out.problems = digits ? Number(digits) : 0;
    const duration = /DURATION\s+([0-9:.]+)/.exec(await page.locator("body").innerText());
    out.duration = duration ? duration[1] : null;
    console.log(JSON.stringify({ event: "listed", topics: out.topics, problems: out.problems,
                                 duration: out.duration }));
    out.stage = "image";
    // the Image panel: its title is the image topic (the topmost text of it: the others are the topic list's
    // and the panel's "waiting for images on" line); its picture, the canvas below the title
    const titles = page.getByText(imageTopic, { exact: true });
    let title = null;
    for (let i = 0; i < (await titles.count()); i++) {
      const box = await titles.nth(i).boundingBox();
      if (box && (!title || box.y < title.y)) title = box;
    }
    // the panel makes its canvas when the first picture arrives (live: once the cell plays)
    const under = (t) => [...document.querySelectorAll("canvas")].some((c) => {
      const b = c.getBoundingClientRect();
      return b.y >= t.y && b.x + b.width > t.x && b.x <= t.x + 10;
    });
    if (title) await page.waitForFunction(under, title, { timeout });
    const canvases = await page.evaluate(() => [...document.querySelectorAll("canvas")].map((c) => {
      const b = c.getBoundingClientRect();
      return { x: b.x, y: b.y, width: b.width, height: b.height };
    }));
    const below = canvases.filter((c) => title && c.y >= title.y && c.x + c.width > title.x && c.x <= title.x + 10);
    if (below.length) {
      const c = below.sort((a, b) => a.y - b.y)[0];
      const clip = { x: c.x, y: c.y, width: Math.min(c.width, 400), height: Math.min(c.height, 300) };
      // a picture is drawn once a message has arrived: take the region until it holds more than a blank
      // fill (whose PNG is a few hundred bytes; a camera picture's, tens of kilobytes), within the timeout
      let shot = await page.screenshot({ clip });
      const deadline = Date.now() + timeout;
      while (shot.length < 8000 && Date.now() < deadline) {
        shot = await page.screenshot({ clip });
      }
      out.image = shot.toString("base64");
      out.image_bytes = shot.length;
    }
    out.stage = "done";
  } catch (e) {
    out.errors.push(`${out.stage}: ${e.message || e}`);
  } finally {
    if (process.env.CHECK_SHOT) await page.screenshot({ path: process.env.CHECK_SHOT });  // to look at, by hand
    await browser.close();
  }
  console.log(JSON.stringify({ event: "done", ...out }));
})();
