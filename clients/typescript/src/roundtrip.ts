// The episode round trip through types generated from openapi/openapi.json
// (openapi-typescript) and openapi-fetch, against a running server:
//
//   npx openapi-typescript ../../openapi/openapi.json -o src/generated/schema.d.ts
//   npx tsc --noEmit --strict && npx tsc && CULDESAC_URL=http://127.0.0.1:8080 node dist/roundtrip.js
//
// Prints "N passed, N failed" and exits non-zero on any failure.

import createClient from "openapi-fetch";
import type { components, paths } from "./generated/schema.js";

type Episode = components["schemas"]["Episode"];
type Sample = components["schemas"]["Sample"];
// JSON trajectories hold SampleFields: `?fields=` may keep only some fields.
type SampleFields = components["schemas"]["SampleFields"];
type Problem = components["schemas"]["Problem"];

const baseUrl = process.env.CULDESAC_URL ?? "http://127.0.0.1:8080";
// The trajectory answers JSON, NDJSON or SSE by Accept; the media-type filter
// types `data` as the JSON form (errors are application/problem+json).
const client = createClient<paths, "application/json" | "application/problem+json">({ baseUrl });

function check(condition: boolean, message: string): asserts condition {
  if (!condition) throw new Error(message);
}

const sleep = (ms: number) => new Promise((resolve) => setTimeout(resolve, ms));

/** POST an episode, then poll GET until it is done. */
async function runEpisode(scenarioId: string, seed: number): Promise<Episode> {
  const created = await client.POST("/v1/episodes", { body: { scenario_id: scenarioId, seed } });
  check(created.response.status === 202, `POST /v1/episodes: ${created.response.status}`);
  check(created.data !== undefined, "POST /v1/episodes: no body");
  const id = created.data.id;
  check(created.response.headers.get("location") === `/v1/episodes/${id}`, "Location");
  const deadline = Date.now() + 120_000;
  for (;;) {
    const { data, response } = await client.GET("/v1/episodes/{id}", { params: { path: { id } } });
    check(data !== undefined, `GET /v1/episodes/${id}: ${response.status}`);
    if (data.status === "completed" || data.status === "failed" || data.status === "cancelled") return data;
    check(Date.now() < deadline, `episode ${id} still ${data.status}`);
    await sleep(100);
  }
}

interface ServerSentEvent {
  event: string;
  id: string | undefined;
  data: string;
}

/** The events of a text/event-stream body, read with a ReadableStream reader, until the stream ends. */
async function* readEvents(body: ReadableStream<Uint8Array>): AsyncGenerator<ServerSentEvent> {
  const reader = body.getReader();
  const decoder = new TextDecoder();
  let buffer = "";
  let event = "message";
  let id: string | undefined;
  let data: string[] = [];
  for (;;) {
    const { done, value } = await reader.read();
    buffer += done ? decoder.decode() : decoder.decode(value, { stream: true });
    const lines = buffer.split(/\r\n|\r|\n/);
    buffer = done ? "" : (lines.pop() ?? "");
    for (const line of lines) {
      if (line === "") {
        if (data.length > 0) yield { event, id, data: data.join("\n") };
        event = "message";
        id = undefined;
        data = [];
      } else if (!line.startsWith(":")) {
        const colon = line.indexOf(":");
        const field = colon < 0 ? line : line.slice(0, colon);
        let value = colon < 0 ? "" : line.slice(colon + 1);
        if (value.startsWith(" ")) value = value.slice(1);
        if (field === "event") event = value;
        else if (field === "data") data.push(value);
        else if (field === "id") id = value;
      }
    }
    if (done) return;
  }
}

let episode: Episode | undefined;

const tests: [string, () => Promise<void>][] = [
  [
    "the snail episode round-trips and its JSON trajectory has `samples` samples",
    async () => {
      episode = await runEpisode("snail", 1);
      check(episode.status === "completed", `status ${episode.status}: ${episode.error}`);
      check(episode.outcome === "reached_goal", `outcome ${episode.outcome}`);
      const samples = episode.samples;
      check(typeof samples === "number" && samples > 0, `samples ${samples}`);
      check(samples === (episode.metrics?.steps ?? -2) + 1, `samples ${samples} vs steps ${episode.metrics?.steps}`);
      const { data, response } = await client.GET("/v1/episodes/{id}/trajectory", {
        params: { path: { id: episode.id } },
      });
      check(data !== undefined, `GET trajectory: ${response.status}`);
      check(data.episode_id === episode.id, "episode_id");
      check(data.samples.length === samples, `${data.samples.length} samples, episode says ${samples}`);
      const last: SampleFields | undefined = data.samples[data.samples.length - 1];
      check(
        last !== undefined && Math.abs((last.t ?? NaN) - (episode.metrics?.time_s ?? NaN)) < 1e-9,
        "last sample's t",
      );
    },
  ],
  [
    "its trajectory as server-sent events is `samples` sample events, then end",
    async () => {
      check(episode !== undefined, "no episode (the previous test failed)");
      const { data: body, response } = await client.GET("/v1/episodes/{id}/trajectory", {
        params: { path: { id: episode.id } },
        headers: { accept: "text/event-stream" },
        parseAs: "stream",
      });
      check(response.status === 200, `GET trajectory (SSE): ${response.status}`);
      check((response.headers.get("content-type") ?? "").startsWith("text/event-stream"), "content-type");
      check(body != null, "no body");
      let samples = 0;
      let end: { status: string; outcome: string | null } | undefined;
      for await (const e of readEvents(body)) {
        check(end === undefined, `event ${e.event} after end`);
        if (e.event === "sample") {
          check(e.id === String(samples), `sample id ${e.id}, expected ${samples}`);
          const sample = JSON.parse(e.data) as Sample;
          check(sample.ranges.length === 8, "eight ranges");
          samples += 1;
        } else if (e.event === "end") {
          end = JSON.parse(e.data) as { status: string; outcome: string | null };
        } else {
          throw new Error(`unexpected event ${e.event}`);
        }
      }
      check(end !== undefined, "the stream ended without an end event");
      check(end.status === "completed" && end.outcome === "reached_goal", `end ${JSON.stringify(end)}`);
      check(samples === episode.samples, `${samples} sample events, episode says ${episode.samples}`);
    },
  ],
  [
    "a params override in the README's shape is sent as typed and echoed back",
    async () => {
      // ControllerSpec.params is the override object `{"fuzzy": {"speed_high": ...}}`;
      // it must type-check as a request body.
      const created = await client.POST("/v1/episodes", {
        body: {
          scenario_id: "u",
          seed: 1,
          max_steps: 10,
          controller: { kind: "genetic_fuzzy", params: { fuzzy: { speed_high: 0.1 } } },
        },
      });
      check(created.response.status === 202, `POST /v1/episodes: ${created.response.status}`);
      check(created.data !== undefined, "no body");
      const params = created.data.controller.params as { fuzzy?: { speed_high?: unknown } };
      check(params.fuzzy?.speed_high === 0.1, `params.fuzzy.speed_high ${JSON.stringify(params.fuzzy)}`);
    },
  ],
  [
    "a value out of range is a 422 problem with a pointer",
    async () => {
      const { data, error, response } = await client.POST("/v1/episodes", {
        body: { scenario_id: "snail", max_steps: 0 },
      });
      check(data === undefined && response.status === 422, `status ${response.status}`);
      const problem: Problem | undefined = error;
      check(problem !== undefined, "no problem body");
      check(response.headers.get("content-type") === "application/problem+json", "content-type");
      check(problem.status === 422, `problem.status ${problem.status}`);
      const pointer = problem.errors?.[0]?.pointer;
      check(pointer === "/max_steps", `pointer ${pointer}`);
    },
  ],
];

let passed = 0;
let failed = 0;
for (const [name, run] of tests) {
  try {
    await run();
    passed += 1;
    console.log(`ok   ${name}`);
  } catch (e) {
    failed += 1;
    console.log(`FAIL ${name}`);
    console.log(e instanceof Error ? (e.stack ?? e.message) : String(e));
  }
}
console.log(`${passed} passed, ${failed} failed`);
process.exitCode = failed > 0 ? 1 : 0;
