// The supervisor path for real VLMs from JavaScript: OpenAI's Node SDK (npm's `openai`, pinned in
// tests/node/package.json, installed by scripts/setup.sh) against `fpc serve-supervisor`: models,
// a vision request, streaming with usage, n > 1, the typed errors, and the API key.
// Usage: node tests/node/openai_node_test.mjs PATH_TO_FPC. Exit 77 (skipped) without the SDK, 1
// under CI (CI=true).
import { spawn, spawnSync } from "node:child_process";
import { mkdtempSync, readFileSync, rmSync } from "node:fs";
import { tmpdir } from "node:os";
import { join } from "node:path";
import { createInterface } from "node:readline";

const fpc = process.argv[2];
const ci = ["1", "true", "yes"].includes((process.env.CI || "").toLowerCase());
let OpenAI;
try {
  ({ default: OpenAI } = await import("openai"));
} catch (e) {
  console.log(`${ci ? "FAIL (CI=true, peers are required)" : "SKIP"}: no npm package openai (${e.message}); ` +
              "run scripts/setup.sh, which runs npm ci in tests/node");
  process.exit(ci ? 1 : 77);
}

const failures = [];
function check(name, cond, detail = "") {
  console.log((cond ? "ok   " : "FAIL ") + name);
  if (!cond) failures.push(`${name}: ${String(typeof detail === "string" ? detail : JSON.stringify(detail)).slice(0, 2000)}`);
}

async function errorOf(call) {
  try {
    await call();
  } catch (e) {
    return e;
  }
  return null;
}

// Starts `fpc serve-supervisor --port 0 ...` and returns [process, base URL] from its first line.
async function serve(args, env = process.env) {
  const p = spawn(fpc, ["serve-supervisor", "--port", "0", "--threads", "1", ...args], { env });
  const first = await new Promise((resolve) => createInterface({ input: p.stdout }).once("line", resolve));
  const m = /(http:\/\/127\.0\.0\.1:\d+\/v1)/.exec(first);
  if (!m) throw new Error(`serve-supervisor did not start: ${first}`);
  return [p, m[1]];
}

const tmp = mkdtempSync(join(tmpdir(), "fpc_openai_node_"));
const procs = [];
try {
  const data = join(tmp, "wrist");
  const r = spawnSync(fpc, ["sim", "failures", "--task", "all", "--episodes", "1", "--seed", "7100", "--camera",
                            "wrist", "--out", data, "--quiet"], { encoding: "utf8" });
  check("sim failures (wrist)", r.status === 0, r.stderr);
  const rec = JSON.parse(readFileSync(join(data, "fpc_failure.jsonl"), "utf8").split("\n")[0]);
  const prompt = rec.messages[0].content.replace("<image>", "");
  const jpeg = readFileSync(join(data, rec.images[0]));
  const url = "data:image/jpeg;base64," + jpeg.toString("base64");
  const vision = [{ type: "image_url", image_url: { url } }, { type: "text", text: prompt }];

  const [server, base] = await serve([]);
  procs.push(server);
  const client = new OpenAI({ baseURL: base, apiKey: "unused", maxRetries: 0 });
  const ids = [];
  for await (const m of client.models.list()) ids.push(m.id);
  check("models.list", JSON.stringify(ids) === JSON.stringify(["fpc-supervisor"]), ids);

  const ask = (content, extra = {}) =>
    client.chat.completions.create({ model: "fpc-supervisor", messages: [{ role: "user", content }], ...extra });
  const c1 = await ask(vision, { temperature: 0, max_tokens: 64 });
  const answer = c1.choices[0].message.content;
  check(`a vision request: '${answer}'`, /^(Yes|No)\./.test(answer) && c1.usage.total_tokens > 0, c1);

  const stream = await ask(vision, { stream: true, stream_options: { include_usage: true } });
  const chunks = [];
  for await (const ch of stream) chunks.push(ch);
  const text = chunks.map((ch) => (ch.choices.length ? ch.choices[0].delta.content || "" : "")).join("");
  check("streaming: the chunks join to the answer, usage last",
        text === answer && chunks.at(-1).usage != null && chunks.at(-2).choices[0].finish_reason === "stop", chunks);

  const c3 = await ask(vision, { n: 2, max_tokens: 1 });
  check("n = 2 and max_tokens = 1", c3.choices.length === 2 && c3.choices[1].message.content.split(" ").length === 1,
        c3);

  let e = await errorOf(() => client.chat.completions.create({ model: "gpt-4o",
                                                               messages: [{ role: "user", content: vision }] }));
  check("a model it does not serve: NotFoundError model_not_found",
        e instanceof OpenAI.NotFoundError && e.code === "model_not_found", String(e));
  e = await errorOf(() => ask("Is the sky blue?"));
  check("text only: BadRequestError image_required",
        e instanceof OpenAI.BadRequestError && e.code === "image_required" && e.param === "messages", String(e));
  e = await errorOf(() => ask(vision, { temperature: 5 }));
  check("temperature out of range: BadRequestError param temperature",
        e instanceof OpenAI.BadRequestError && e.param === "temperature", String(e));
  server.kill("SIGTERM");

  const [keyed, kbase] = await serve([], { ...process.env, FPC_SUPERVISOR_API_KEY: "sk-test" });
  procs.push(keyed);
  e = await errorOf(() => new OpenAI({ baseURL: kbase, apiKey: "sk-wrong", maxRetries: 0 }).models.list());
  check("with FPC_SUPERVISOR_API_KEY set, a wrong key: AuthenticationError", e instanceof OpenAI.AuthenticationError,
        String(e));
  const ok = await new OpenAI({ baseURL: kbase, apiKey: "sk-test", maxRetries: 0 }).chat.completions.create(
      { model: "fpc-supervisor", messages: [{ role: "user", content: vision }] });
  check("the key: an answer", ok.choices[0].message.content === answer, ok);
} catch (e) {
  check("ran to its end", false, e.stack || String(e));
} finally {
  for (const p of procs) if (p.exitCode === null) p.kill("SIGKILL");
  rmSync(tmp, { recursive: true, force: true });
}

if (failures.length) {
  console.log(failures.join("\n"));
  process.exit(1);
}
console.log("openai node tests passed");
