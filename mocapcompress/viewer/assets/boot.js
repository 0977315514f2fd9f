// Runs first: records every error for the self-check, then turns the gzipped modules into blob:
// URLs named by an import map and starts the viewer module. Classic script, so no import is needed.
(() => {
  const errors = (window.mcErrors = []);
  const note = (text) => errors.push(String(text));
  const consoleError = console.error.bind(console);
  console.error = (...args) => { note(args.map((a) => (a && a.message) || a).join(" ")); consoleError(...args); };
  addEventListener("error", (e) => note(e.message || `failed to load ${e.target && (e.target.src || e.target.href)}`), true);
  addEventListener("unhandledrejection", (e) => note(`unhandled rejection: ${(e.reason && e.reason.message) || e.reason}`));
  // A fetch the Content-Security-Policy blocked: the page was about to use the network.
  addEventListener("securitypolicyviolation", (e) => note(`blocked ${e.blockedURI} (${e.violatedDirective})`));

  const bytes = (b64) => {
    const text = atob(b64);
    const out = new Uint8Array(text.length);
    for (let i = 0; i < text.length; i++) out[i] = text.charCodeAt(i);
    return out;
  };
  const inflate = (b64) =>
    new Response(new Blob([bytes(b64)]).stream().pipeThrough(new DecompressionStream("gzip"))).arrayBuffer();
  window.mcBytes = bytes;
  window.mcInflate = inflate;

  const start = async () => {
    const modules = JSON.parse(document.getElementById("mc-modules").textContent);
    const imports = {};
    await Promise.all(Object.entries(modules).map(async ([name, b64]) => {
      imports[name] = URL.createObjectURL(new Blob([await inflate(b64)], { type: "text/javascript" }));
    }));
    const map = document.createElement("script");
    map.type = "importmap";
    map.textContent = JSON.stringify({ imports });
    document.head.append(map);
    const main = document.createElement("script");
    main.type = "module";
    main.textContent = 'import { main } from "mocapcompress/viewer"; main();';
    document.body.append(main);
  };
  addEventListener("DOMContentLoaded", () => start().catch((e) => {
    note(`boot: ${e.message || e}`);
    // The viewer module never ran: the self-check still says so, for a headless reader.
    document.getElementById("selftest").textContent = JSON.stringify({ ok: false, clips: [], console_errors: errors });
  }));
})();
